// Mesh validation and generated normals, shared by every importer.
#include "scene/importers.h"

namespace yafrid {

namespace {
Status validate_indices(const MeshDesc& mesh, const std::string& where) {
    const size_t n = mesh.positions.size();
    if (mesh.indices.size() % 3 != 0) {
        return make_error(ErrorCode::kParse, "{}: index count {} is not a multiple of 3", where,
                          mesh.indices.size());
    }
    for (size_t i = 0; i < mesh.indices.size(); ++i) {
        if (mesh.indices[i] >= n) {
            return make_error(ErrorCode::kParse,
                              "{}: index {} (at position {}) is out of range: the mesh has {} "
                              "vertices",
                              where, mesh.indices[i], i, n);
        }
    }
    return {};
}

// Every per-vertex attribute is absent or one per position.
Status check_attribute_sizes(const MeshDesc& mesh, const std::string& where) {
    const size_t n = mesh.positions.size();
    auto check_size = [&](size_t size, const char* what) -> Status {
        if (size != 0 && size != n) {
            return make_error(ErrorCode::kParse, "{}: {} has {} entries but there are {} vertices",
                              where, what, size, n);
        }
        return {};
    };
    YAFRID_TRY(check_size(mesh.normals.size(), "NORMAL"));
    YAFRID_TRY(check_size(mesh.uvs.size(), "TEXCOORD_0"));
    YAFRID_TRY(check_size(mesh.uvs1.size(), "TEXCOORD_1"));
    YAFRID_TRY(check_size(mesh.tangents.size(), "TANGENT"));
    YAFRID_TRY(check_size(mesh.colors.size(), "COLOR_0"));
    YAFRID_TRY(check_size(mesh.joints.size(), "JOINTS_0"));
    YAFRID_TRY(check_size(mesh.joint_weights.size(), "WEIGHTS_0"));
    for (const MorphTargetDesc& t : mesh.targets) {
        YAFRID_TRY(check_size(t.positions.size(), "a morph target's POSITION"));
        YAFRID_TRY(check_size(t.normals.size(), "a morph target's NORMAL"));
        YAFRID_TRY(check_size(t.tangents.size(), "a morph target's TANGENT"));
    }
    return {};
}
}  // namespace

Status finish_mesh(MeshDesc& mesh, const std::string& where) {
    const size_t n = mesh.positions.size();
    YAFRID_TRY(validate_indices(mesh, where));
    for (size_t i = 0; i < n; ++i) {
        if (!is_finite(mesh.positions[i])) {
            return make_error(ErrorCode::kParse, "{}: vertex {} has a non-finite position", where,
                              i);
        }
    }
    YAFRID_TRY(check_attribute_sizes(mesh, where));

    bool need_normals = mesh.normals.empty();
    if (!need_normals) {
        for (Vec3f& nn : mesh.normals) {
            float l = length(nn);
            if (!(l > 0) || !std::isfinite(l)) {
                need_normals = true;
                break;
            }
            nn = nn / l;
        }
    }
    if (need_normals) {
        // Area-weighted face normals (the cross product's length is twice the area).
        std::vector<Vec3f> acc(n, Vec3f(0.0f));
        for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
            uint32_t a = mesh.indices[t], b = mesh.indices[t + 1], c = mesh.indices[t + 2];
            Vec3f fn =
                cross(mesh.positions[b] - mesh.positions[a], mesh.positions[c] - mesh.positions[a]);
            acc[a] += fn;
            acc[b] += fn;
            acc[c] += fn;
        }
        mesh.normals.resize(n);
        for (size_t i = 0; i < n; ++i) {
            float l = length(acc[i]);
            mesh.normals[i] = l > 0 ? acc[i] / l : Vec3f(0, 0, 1);
        }
    }
    return {};
}

Status make_flat_shaded(MeshDesc& mesh, const std::string& where) {
    YAFRID_TRY(validate_indices(mesh, where));
    YAFRID_TRY(check_attribute_sizes(mesh, where));
    MeshDesc flat;
    flat.name = mesh.name;
    flat.material = mesh.material;
    flat.weights = mesh.weights;
    flat.targets.resize(mesh.targets.size());
    const size_t count = mesh.indices.size();
    flat.positions.reserve(count);
    flat.normals.reserve(count);
    auto copy = [&](const auto& src, auto& dst, uint32_t i) {
        if (!src.empty()) dst.push_back(src[i]);
    };
    for (size_t t = 0; t + 2 < count; t += 3) {
        const uint32_t* tri = &mesh.indices[t];
        Vec3f fn = cross(mesh.positions[tri[1]] - mesh.positions[tri[0]],
                         mesh.positions[tri[2]] - mesh.positions[tri[0]]);
        float l = length(fn);
        // A degenerate triangle has no area and is never hit; any unit normal will do.
        fn = l > 0 && std::isfinite(l) ? fn / l : Vec3f(0, 0, 1);
        for (int k = 0; k < 3; ++k) {
            flat.positions.push_back(mesh.positions[tri[k]]);
            flat.normals.push_back(fn);
            copy(mesh.uvs, flat.uvs, tri[k]);
            copy(mesh.uvs1, flat.uvs1, tri[k]);
            copy(mesh.tangents, flat.tangents, tri[k]);
            copy(mesh.colors, flat.colors, tri[k]);
            copy(mesh.joints, flat.joints, tri[k]);
            copy(mesh.joint_weights, flat.joint_weights, tri[k]);
            for (size_t t = 0; t < mesh.targets.size(); ++t) {
                copy(mesh.targets[t].positions, flat.targets[t].positions, tri[k]);
                copy(mesh.targets[t].normals, flat.targets[t].normals, tri[k]);
                copy(mesh.targets[t].tangents, flat.targets[t].tangents, tri[k]);
            }
            flat.indices.push_back(uint32_t(flat.positions.size() - 1));
        }
    }
    mesh = std::move(flat);
    return {};
}

}  // namespace yafrid
