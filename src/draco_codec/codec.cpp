// Draco's decoder and encoder behind draco_codec's interface.
#include "draco_codec/codec.h"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <array>
#include <memory>

namespace yafrid::draco_codec {

bool decode(const uint8_t* data, size_t size, Mesh* out, std::string* error) {
    try {
        draco::DecoderBuffer buffer;
        buffer.Init(reinterpret_cast<const char*>(data), size);
        draco::Decoder decoder;
        auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
        if (!decoded.ok()) {
            *error = decoded.status().error_msg_string();
            return false;
        }
        std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
        out->points = mesh->num_points();
        out->indices.clear();
        out->indices.reserve(size_t(mesh->num_faces()) * 3);
        for (draco::FaceIndex f(0); f < mesh->num_faces(); ++f) {
            const auto& face = mesh->face(f);
            for (int k = 0; k < 3; ++k) out->indices.push_back(face[k].value());
        }
        out->attributes.clear();
        for (int a = 0; a < mesh->num_attributes(); ++a) {
            const draco::PointAttribute* pa = mesh->attribute(a);
            const int n = pa->num_components();
            if (n < 1 || n > 4) {
                *error = "an attribute has " + std::to_string(n) + " components";
                return false;
            }
            Attribute attr;
            attr.unique_id = int(pa->unique_id());
            attr.components = n;
            attr.values.resize(out->points * size_t(n));
            std::array<float, 4> v{};
            for (draco::PointIndex i(0); i < mesh->num_points(); ++i) {
                if (!pa->ConvertValue<float>(pa->mapped_index(i), int8_t(n), v.data())) {
                    *error = "attribute " + std::to_string(attr.unique_id) + ": value " +
                             std::to_string(i.value()) + " does not convert to floats";
                    return false;
                }
                for (int c = 0; c < n; ++c) attr.values[size_t(i.value()) * n + c] = v[c];
            }
            out->attributes.push_back(std::move(attr));
        }
        return true;
    } catch (const std::exception& e) {
        *error = e.what();
        return false;
    }
}

bool encode(Mesh* in, int position_bits, std::vector<uint8_t>* out, std::string* error) {
    draco::Mesh mesh;
    mesh.set_num_points(uint32_t(in->points));
    for (Attribute& attr : in->attributes) {
        draco::GeometryAttribute::Type type = draco::GeometryAttribute::GENERIC;
        if (attr.semantic == "POSITION") type = draco::GeometryAttribute::POSITION;
        if (attr.semantic == "NORMAL") type = draco::GeometryAttribute::NORMAL;
        if (attr.semantic.starts_with("TEXCOORD_")) type = draco::GeometryAttribute::TEX_COORD;
        if (attr.semantic.starts_with("COLOR_")) type = draco::GeometryAttribute::COLOR;
        if (attr.components < 1 || attr.components > 4 ||
            attr.values.size() != in->points * size_t(attr.components)) {
            *error = attr.semantic + ": wrong number of values";
            return false;
        }
        draco::GeometryAttribute ga;
        ga.Init(type, nullptr, int8_t(attr.components), draco::DT_FLOAT32, false,
                int64_t(sizeof(float)) * attr.components, 0);
        int id = mesh.AddAttribute(ga, true, uint32_t(in->points));
        for (size_t i = 0; i < in->points; ++i) {
            mesh.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(uint32_t(i)),
                                                  &attr.values[i * size_t(attr.components)]);
        }
        attr.unique_id = int(mesh.attribute(id)->unique_id());
    }
    for (size_t f = 0; f + 2 < in->indices.size(); f += 3) {
        draco::Mesh::Face face;
        for (int k = 0; k < 3; ++k) face[k] = draco::PointIndex(in->indices[f + k]);
        mesh.AddFace(face);
    }
    draco::Encoder encoder;
    if (position_bits > 0) {
        encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, position_bits);
        encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
    } else {
        encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
    }
    draco::EncoderBuffer buffer;
    draco::Status status = encoder.EncodeMeshToBuffer(mesh, &buffer);
    if (!status.ok()) {
        *error = status.error_msg_string();
        return false;
    }
    out->assign(buffer.data(), buffer.data() + buffer.size());
    return true;
}

}  // namespace yafrid::draco_codec
