// The Distributor's projects: creation (the scene checked once, the frame cut into units),
// listing, cancelling, deleting, results and the analysis picture (see distributor.h).
#include <spdlog/spdlog.h>

#include "optimize/importance_map.h"
#include "optimize/partition.h"
#include "scene/scene.h"
#include "server/analyst.h"
#include "server/distributor.h"
#include "util/files.h"

namespace yafrid {

namespace fs = std::filesystem;

namespace {

// Work units per frame: tiles of `workunit` pixels, or one unit per frame when workunit is 0 or
// covers the frame (coarse-grained, for animations).
int64_t tiles_per_frame(const ProjectSettings& s) {
    if (s.workunit <= 0 || (s.workunit >= s.width && s.workunit >= s.height)) return 1;
    return ((int64_t(s.width) + s.workunit - 1) / s.workunit) *
           ((int64_t(s.height) + s.workunit - 1) / s.workunit);
}

// The work units [begin, end) of a project cut into tiles, in order (frame by frame, each frame
// by rows): tiles of `workunit` pixels grown by `overlap`, or whole frames. The unit of an index
// is always the same, so a huge project's units can be made a batch at a time.
std::vector<UnitRecord> make_units(const std::string& project_id, const ProjectSettings& s,
                                   int64_t begin, int64_t end) {
    std::vector<UnitRecord> units;
    units.reserve(size_t(std::max<int64_t>(end - begin, 0)));
    const int64_t per_frame = tiles_per_frame(s);
    const int size = s.workunit;
    const int64_t columns = per_frame == 1 ? 1 : (int64_t(s.width) + size - 1) / size;
    for (int64_t k = begin; k < end; ++k) {
        UnitRecord u;
        u.project_id = project_id;
        u.frame = int(s.frame_first + k / per_frame);
        if (per_frame == 1) {
            u.region = u.core = Region{0, 0, s.width, s.height};
        } else {
            const int64_t t = k % per_frame;
            const int x = int(t % columns) * size, y = int(t / columns) * size;
            u.core = Region{x, y, std::min(x + size, s.width), std::min(y + size, s.height)};
            u.region = grow_region(u.core, s.overlap, s.width, s.height);
        }
        units.push_back(std::move(u));
    }
    return units;
}

// The photon units of a project with photons: one per frame, the whole frame its region.
std::vector<UnitRecord> photon_units(const std::string& project_id, const ProjectSettings& s) {
    std::vector<UnitRecord> units;
    if (s.photons <= 0) return units;
    for (int frame = s.frame_first; frame <= s.frame_last; ++frame) {
        UnitRecord u;
        u.project_id = project_id;
        u.frame = frame;
        u.region = u.core = Region{0, 0, s.width, s.height};
        u.kind = UnitKind::kPhotons;
        u.scheduling = Scheduling::kQueue;
        units.push_back(u);
    }
    return units;
}

// A client's own task plan: the cores must tile the frame exactly, each region hold its core;
// the plan applies to every frame of the project.
Result<std::vector<UnitRecord>> units_from_plan(const std::string& project_id,
                                                const ProjectSettings& s,
                                                const std::vector<ClientTask>& plan) {
    if (plan.size() > 100000)
        return make_error(ErrorCode::kInvalidArgument, "units: expected 1 to 100000 tasks");
    std::vector<uint8_t> covered(size_t(s.width) * s.height, 0);
    std::vector<UnitRecord> tasks;
    for (size_t i = 0; i < plan.size(); ++i) {
        std::string where = fmt::format("units[{}]", i);
        const Region& core = plan[i].core;
        const Region& region = plan[i].region;
        if (core.x1 > s.width || core.y1 > s.height || region.x1 > s.width || region.y1 > s.height)
            return make_error(ErrorCode::kInvalidArgument, "{}: outside the {}x{} frame", where,
                              s.width, s.height);
        if (core.x0 < region.x0 || core.y0 < region.y0 || core.x1 > region.x1 ||
            core.y1 > region.y1)
            return make_error(ErrorCode::kInvalidArgument,
                              "{}: the core must lie inside the region", where);
        for (int y = core.y0; y < core.y1; ++y)
            for (int x = core.x0; x < core.x1; ++x)
                if (covered[size_t(y) * s.width + x]++)
                    return make_error(ErrorCode::kInvalidArgument,
                                      "{}: overlaps another task's core at pixel {},{}", where, x,
                                      y);
        UnitRecord u;
        u.project_id = project_id;
        u.core = core;
        u.region = region;
        u.params.light_samples = plan[i].light_samples.value_or(s.light_samples);
        u.params.max_depth = plan[i].max_depth.value_or(s.max_depth);
        tasks.push_back(u);
    }
    for (size_t i = 0; i < covered.size(); ++i)
        if (!covered[i])
            return make_error(ErrorCode::kInvalidArgument,
                              "units: pixel {},{} is in no task's core", int(i % s.width),
                              int(i / s.width));
    // A plan with blend bands has every tile trace the ring around it (hands_in_edge_sums).
    bool blended = false;
    for (const UnitRecord& u : tasks) blended = blended || !(u.region == u.core);
    for (UnitRecord& u : tasks) u.params.trace_ring = blended;
    std::vector<UnitRecord> units;
    for (int frame = s.frame_first; frame <= s.frame_last; ++frame)
        for (UnitRecord u : tasks) {
            u.frame = frame;
            units.push_back(std::move(u));
        }
    return units;
}

}  // namespace

// Distributor Projects

Result<ProjectStatus> Distributor::create_project(const ProjectRequest& request) {
    // The limits first: they cost nothing, and a huge request must not reach the store.
    const ProjectSettings& s = request.settings;
    int64_t frames = int64_t(s.frame_last) - s.frame_first + 1;
    double paths = double(s.width) * s.height * double(s.spp) * double(frames);
    if (paths > settings_.max_paths_per_project)
        return make_error(ErrorCode::kInvalidArgument,
                          "settings: {}x{} pixels x {} spp x {} frame(s) = {:.3g} paths, over this "
                          "server's limit of {:.3g} per project",
                          s.width, s.height, s.spp, frames, paths, settings_.max_paths_per_project);
    int64_t per_frame = 1;
    if (!request.plan.empty()) {
        per_frame = int64_t(request.plan.size());
    } else if (s.partition != "magarro") {
        per_frame = tiles_per_frame(s);
    }
    if (s.partition != "magarro" && per_frame * frames > settings_.max_units_per_project)
        return make_error(
            ErrorCode::kInvalidArgument,
            "settings.workunit: {} work units ({} per frame x {} frame(s)), over this "
            "server's limit of {} per project: choose larger tiles",
            per_frame * frames, per_frame, frames, settings_.max_units_per_project);
    if (!request.owner_id.empty()) {
        auto open = context_.store.open_work_of(request.owner_id);
        if (!open.ok()) return open.error();
        auto [projects, units] = *open;
        if (projects >= settings_.max_open_projects_per_client)
            return make_error(ErrorCode::kExhausted,
                              "you have {} open projects, this server's limit per client "
                              "(--max-open-projects-per-client); wait for one to finish or "
                              "cancel one",
                              projects);
        // A MAgArRO project's units are planned later; its analysis unit counts now.
        int64_t adding = s.partition == "magarro" ? 1 : per_frame * frames;
        if (s.photons > 0 && !s.quote) adding += frames;  // a photon unit per frame
        if (units + adding > settings_.max_queued_units_per_client)
            return make_error(ErrorCode::kExhausted,
                              "{} work units of yours are not done yet and this project adds {}, "
                              "over this server's limit of {} per client "
                              "(--max-queued-units-per-client)",
                              units, adding, settings_.max_queued_units_per_client);
    }
    // From here until the project is stored the garbage collector leaves its blobs alone.
    std::shared_lock<std::shared_mutex> taking_blobs(blobs_mutex_);
    // The files' sizes, from the pool, before anything is written: one blob listed under many
    // names counts once per name.
    uint64_t scene_bytes = 0;
    for (const auto& [path, hash] : request.scene.files) {
        if (!context_.pool.contains(hash))
            return make_error(ErrorCode::kInvalidArgument,
                              "scene.files['{}']: blob {} has not been uploaded (PUT "
                              "/api/v1/blobs/{})",
                              path, hash, hash);
        std::error_code ec;
        scene_bytes += fs::file_size(context_.pool.path_of(hash), ec);
    }
    if (scene_bytes > settings_.max_scene_bytes)
        return make_error(ErrorCode::kInvalidArgument,
                          "scene.files: {} files of {} bytes in all, over this server's limit of "
                          "{} bytes per scene (--max-scene-bytes)",
                          request.scene.files.size(), scene_bytes, settings_.max_scene_bytes);
    // The scene is parsed once, here, so a bad one is refused with the engine's message.
    auto mh = context_.pool.put(to_json(request.scene).dump());
    if (!mh.ok()) return mh.error();
    fs::path dir = context_.scenes_dir / *mh;
    std::map<std::string, fs::path> copied;  // blob -> its first copy here
    for (const auto& [path, hash] : request.scene.files) {
        fs::path target = dir / path;
        std::error_code ec;
        if (fs::exists(target, ec)) continue;
        fs::create_directories(target.parent_path(), ec);
        // One copy of each blob, a second one beside the pool's (Distributor::scene_blob restores
        // a corrupt blob from it); a blob under several names is linked to its first copy.
        if (auto it = copied.find(hash); it != copied.end()) {
            fs::create_hard_link(it->second, target, ec);
            if (!ec) continue;
        }
        auto data = context_.pool.get(hash);
        if (!data.ok()) return data.error();
        YAFRID_TRY(write_binary_file(target, data->data(), data->size()));
        copied.emplace(hash, target);
    }
    auto scene = load_scene(dir / request.scene.entry);
    if (!scene.ok()) {
        std::string msg = scene.error().message;
        // Name the file as the client knows it, not our folder.
        std::string prefix = dir.string() + "/";
        for (size_t at; (at = msg.find(prefix)) != std::string::npos;) msg.erase(at, prefix.size());
        return Error(ErrorCode::kUnsupported, msg);
    }
    std::vector<std::string> warnings;  // what the importer skipped, for the answer
    for (std::string w : scene->warnings) {
        std::string prefix = dir.string() + "/";
        for (size_t at; (at = w.find(prefix)) != std::string::npos;) w.erase(at, prefix.size());
        warnings.push_back(std::move(w));
    }
    const ProjectSettings& settings = request.settings;
    if (!settings.camera.empty() && find_camera(*scene, settings.camera) < 0) {
        return make_error(ErrorCode::kUnsupported,
                          "settings.camera: the scene has no camera '{}' (cameras: {})",
                          settings.camera, camera_list(*scene));
    }
    ProjectRecord p;
    p.id = "p-" + context_.token(6);
    p.name = request.name.empty() ? request.scene.entry : request.name;
    p.owner_id = request.owner_id;
    p.group_id = request.group_id;
    p.manifest_hash = *mh;
    p.settings_json = to_json(settings).dump();
    p.priority = settings.priority;
    p.created_ms = p.updated_ms = now();
    // A frame with photons has a photon unit, first: its map is every tile's. A quote renders
    // nothing: it predicts the photon passes too.
    std::vector<UnitRecord> units;
    if (!settings.quote) units = photon_units(p.id, settings);
    std::vector<UnitRecord> rest;
    if (!request.plan.empty()) {
        auto planned = units_from_plan(p.id, settings, request.plan);
        if (!planned.ok()) return planned.error();
        rest = std::move(planned.value());
    } else if (settings.partition == "magarro") {
        rest = {analysis_unit(p.id, settings)};
    } else {
        // A huge project answers at once: its first units are stored with it, the rest are
        // added in batches by a job (Distributor::fill_project) while the first are rendered.
        const int64_t total = per_frame * frames;  // tiles_per_frame, checked above
        const int64_t now_made = std::min(total, kUnitsInline);
        rest = make_units(p.id, settings, 0, now_made);
        p.units_pending = total - now_made;
    }
    units.insert(units.end(), std::make_move_iterator(rest.begin()),
                 std::make_move_iterator(rest.end()));
    YAFRID_TRY(add_project(p, units));
    if (p.units_pending > 0) {
        spdlog::info("project {} '{}': {} work units, {} of them added in batches", p.id, p.name,
                     int64_t(units.size()) + p.units_pending, p.units_pending);
        schedule_fill(p.id);
    } else {
        spdlog::info("project {} '{}': {} work units", p.id, p.name, units.size());
    }
    auto made = status_of(std::move(p), false);
    if (made.ok()) made->warnings = std::move(warnings);
    return made;
}

Status Distributor::add_project(const ProjectRecord& project,
                                const std::vector<UnitRecord>& units) {
    YAFRID_TRY(context_.store.create_project(project, units));
    on_units_changed();
    return {};
}

Result<ProjectRecord> Distributor::project_record(const std::string& id) {
    auto p = context_.store.get_project(id);
    if (!p.ok()) return p.error();
    if (!p->has_value()) return make_error(ErrorCode::kNotFound, "no project '{}'", id);
    return std::move(**p);
}

Result<ProjectStatus> Distributor::status_of(ProjectRecord project, bool with_units) {
    ProjectStatus status;
    auto summary = context_.store.unit_summary(project.id);
    if (!summary.ok()) return summary.error();
    status.summary = *summary;
    if (with_units) {
        auto units = context_.store.list_units(project.id);
        if (!units.ok()) return units.error();
        status.units = std::move(units.value());
    }
    auto results = context_.store.frame_results(project.id);
    if (!results.ok()) return results.error();
    status.project = std::move(project);
    status.results = std::move(results.value());
    status.now_ms = now();
    return status;
}

Result<std::vector<UnitRecord>> Distributor::units_page(const std::string& id, int64_t after,
                                                        int limit) {
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    return context_.store.list_units_page(id, after, limit);
}

Result<ProjectStatus> Distributor::project(const std::string& id, bool with_units) {
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    return status_of(std::move(p.value()), with_units);
}

Result<std::vector<ProjectStatus>> Distributor::list_projects(const std::string& owner_id,
                                                              const std::set<std::string>& groups) {
    ProjectQuery q;
    q.all = owner_id.empty();
    q.owner_id = owner_id;
    q.groups = groups;
    return list_projects(q);
}

Result<std::vector<ProjectStatus>> Distributor::list_projects(const ProjectQuery& query) {
    auto ps = context_.store.list_projects_page(query);
    if (!ps.ok()) return ps.error();
    std::vector<ProjectStatus> out;
    out.reserve(ps->size());
    for (ProjectRecord& p : *ps) {
        auto s = status_of(std::move(p), false);
        if (!s.ok()) return s.error();
        out.push_back(std::move(s.value()));
    }
    return out;
}

Status Distributor::cancel(const std::string& id) {
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    if (is_final(p->state))
        return make_error(ErrorCode::kConflict, "project {} is already {}", id,
                          project_state_name(p->state));
    // Final at once (none of its units is leased any more); its queued units are failed a batch
    // per job, off the request path.
    auto c = context_.store.cancel_project(id, now(), true);
    if (!c.ok()) return c.error();
    on_units_changed();  // its auctioned tasks leave the board
    schedule_cancel(id);
    return {};
}

Status Distributor::remove(const std::string& id) {
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    // Gone at once for every request (no listing shows it, none of its units is leased); its
    // rows go a batch at a time off the request path (a huge project has millions).
    auto d = context_.store.start_deleting_project(id, now());
    if (!d.ok()) return d.error();
    if (!*d) return make_error(ErrorCode::kNotFound, "no project {}", id);
    on_units_changed();
    notify_changed();
    schedule_delete(id);
    return {};
}

Result<Blob> Distributor::result(const std::string& id, std::optional<int> frame,
                                 const std::string& format) {
    if (format != "png" && format != "exr")
        return make_error(ErrorCode::kInvalidArgument, "format: png or exr");
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    if (p->state != ProjectState::kDone)
        return make_error(ErrorCode::kConflict, "project {} is {}, not done", id,
                          project_state_name(p->state));
    auto results = context_.store.frame_results(id);
    if (!results.ok()) return results.error();
    int wanted = frame.value_or(results->empty() ? 0 : results->front().frame);
    for (const FrameResult& r : *results) {
        if (r.frame != wanted) continue;
        auto data = context_.pool.get(format == "png" ? r.png_hash : r.exr_hash);
        if (!data.ok()) return data.error();
        return Blob{format == "png" ? "image/png" : "image/x-exr", std::move(data.value())};
    }
    return make_error(ErrorCode::kNotFound, "project {} has no frame {}", id, wanted);
}

namespace {

// Whether two projects' settings give the same picture but for MAgArRO's optimization (and how
// the frame was cut, which does not change a plain render's pixels).
bool same_picture(const ProjectSettings& a, const ProjectSettings& b) {
    return a.width == b.width && a.height == b.height && a.spp == b.spp &&
           a.light_samples == b.light_samples && a.max_depth == b.max_depth && a.seed == b.seed &&
           a.frame_first == b.frame_first && a.frame_last == b.frame_last && a.fps == b.fps &&
           a.camera == b.camera && a.view == b.view && a.photons == b.photons &&
           a.photon_radius == b.photon_radius && a.pixel_filter == b.pixel_filter;
}

}  // namespace

Result<Comparison> Distributor::compare_with_none(const std::string& id,
                                                  const std::vector<ProjectRecord>& candidates,
                                                  std::optional<int> frame) {
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    if (p->state != ProjectState::kDone)
        return make_error(ErrorCode::kConflict, "project {} is {}, not done", id,
                          project_state_name(p->state));
    auto s = settings_of(*p);
    if (!s.ok()) return s.error();
    if (s->optimization == "none")
        return make_error(ErrorCode::kConflict,
                          "project {} was rendered at optimization level none: there is nothing "
                          "to compare it with",
                          id);
    // The pictures are compared in memory: two float frames and their difference.
    constexpr int64_t kMaxPixels = int64_t(1) << 24;
    if (int64_t(s->width) * s->height > kMaxPixels)
        return make_error(ErrorCode::kUnsupported,
                          "project {}: {}x{} is too large to compare on the server (at most {} "
                          "pixels); download both EXRs instead",
                          id, s->width, s->height, kMaxPixels);
    const ProjectRecord* reference = nullptr;
    for (const ProjectRecord& c : candidates) {
        if (c.id == id || c.state != ProjectState::kDone || c.manifest_hash != p->manifest_hash)
            continue;
        auto cs = settings_of(c);
        if (!cs.ok() || cs->optimization != "none" || !same_picture(*cs, *s)) continue;
        if (!reference || c.finished_ms > reference->finished_ms) reference = &c;
    }
    if (!reference)
        return make_error(ErrorCode::kNotFound,
                          "no finished render of project {}'s scene with the same settings at "
                          "optimization level none (re-run it at level none to compare)",
                          id);
    Comparison out;
    out.reference_id = reference->id;
    out.frame = frame.value_or(s->frame_first);
    auto read_frame = [&](const std::string& project_id) -> Result<Image> {
        auto results = context_.store.frame_results(project_id);
        if (!results.ok()) return results.error();
        for (const FrameResult& r : *results) {
            if (r.frame != out.frame) continue;
            auto bytes = context_.pool.get(r.exr_hash);  // checks the blob's hash
            if (!bytes.ok()) return bytes.error();
            return read_exr(context_.pool.path_of(r.exr_hash));
        }
        return make_error(ErrorCode::kNotFound, "project {} has no frame {}", project_id,
                          out.frame);
    };
    auto mine = read_frame(id);
    if (!mine.ok()) return mine.error();
    auto plain = read_frame(reference->id);
    if (!plain.ok()) return plain.error();
    if (mine->width() != plain->width() || mine->height() != plain->height())
        return make_error(ErrorCode::kConflict, "projects {} and {} have frames of other sizes", id,
                          reference->id);
    out.difference = compare_displayed(*mine, *plain);
    auto png = encode_png(difference_image(*mine, *plain, out.scale));
    if (!png.ok()) return png.error();
    out.png = std::move(png.value());
    return out;
}

Result<SceneManifest> Distributor::scene(const std::string& id) {
    auto p = project_record(id);
    if (!p.ok()) return p.error();
    auto text = context_.pool.get(p->manifest_hash);
    if (!text.ok()) return text.error();
    auto j = parse_json(*text, "manifest");
    if (!j.ok()) return j.error();
    return scene_manifest_from_json(*j);
}

Result<Blob> Distributor::unit_image(const std::string& id, int64_t unit_id) {
    auto u = context_.store.get_unit(unit_id);
    if (!u.ok()) return u.error();
    if (!u->has_value() || (*u)->project_id != id)
        return make_error(ErrorCode::kNotFound, "project {} has no unit {}", id, unit_id);
    const UnitRecord& unit = **u;
    if (unit.kind == UnitKind::kAnalysis)
        return make_error(
            ErrorCode::kNotFound,
            "unit {} is the analysis (its picture is GET /api/v1/projects/{}/analysis)", unit_id,
            id);
    if (unit.kind != UnitKind::kRender)
        return make_error(ErrorCode::kNotFound, "unit {} is frame {}'s photon map, not an image",
                          unit_id, unit.frame);
    if (unit.state != UnitState::kDone || unit.result_hash.empty())
        return make_error(ErrorCode::kConflict, "unit {} is {}, not done", unit_id,
                          unit_state_name(unit.state));
    auto bytes = context_.pool.get(unit.result_hash);
    if (!bytes.ok()) return bytes.error();
    auto s = fixed_settings(id);
    if (!s.ok()) return s.error();
    // A tile with edge sums shows its pixels as it made them: its edge pixels from its own
    // samples alone (the frame's are made with its neighbours').
    auto tile = decode_tile_result(*bytes, unit.region, s->width, s->height,
                                   hands_in_edge_sums(*s, unit.region, unit.core, unit.params));
    if (!tile.ok()) return tile.error();
    auto png = encode_png(tile->pixels);
    if (!png.ok()) return png.error();
    return Blob{"image/png", std::move(png.value())};
}

Result<Blob> Distributor::analysis_picture(const std::string& id) {
    auto p = project(id);
    if (!p.ok()) return p.error();
    const UnitRecord* analysis = nullptr;
    for (const UnitRecord& u : p->units)
        if (u.kind == UnitKind::kAnalysis) analysis = &u;
    if (!analysis)
        return make_error(ErrorCode::kNotFound,
                          "project {} has no analysis (it was not submitted with partition "
                          "magarro)",
                          id);
    if (analysis->state != UnitState::kDone)
        return make_error(ErrorCode::kConflict, "project {}: the analysis unit is {}", id,
                          unit_state_name(analysis->state));
    auto s = settings_of(p->project);
    if (!s.ok()) return s.error();
    auto bytes = context_.pool.get(analysis->result_hash);
    if (!bytes.ok()) return bytes.error();
    auto image = decode_tile(*bytes, analysis->region.width(), analysis->region.height());
    if (!image.ok()) return image.error();
    ImportanceMap map(image->width(), image->height());
    for (int y = 0; y < map.height(); ++y)
        for (int x = 0; x < map.width(); ++x) map.at(x, y) = image->at(x, y).x;
    ImportanceMap frame = map.resized(s->width, s->height);
    std::vector<Zone> zones;
    for (const UnitRecord& u : p->units)
        if (u.kind == UnitKind::kRender && u.frame == s->frame_first)
            zones.push_back(Zone{u.core, 0, 0});
    auto png = encode_png(draw_partition(frame, zones));
    if (!png.ok()) return png.error();
    return Blob{"image/png", std::move(png.value())};
}

bool Distributor::fill_project(const std::string& id) {
    auto p = context_.store.get_project(id);
    if (!p.ok()) {
        spdlog::error("project {}: adding its units: {}", id, p.error().message);
        return false;  // the periodic resume tries again
    }
    if (!p->has_value() || is_final((*p)->state) || (*p)->units_pending <= 0) return false;
    const ProjectRecord& project = **p;
    auto s = settings_of(project);
    if (!s.ok()) {
        set_failed(id, "adding its units: " + s.error().message);
        return false;
    }
    const int64_t total = tiles_per_frame(*s) * (int64_t(s->frame_last) - s->frame_first + 1);
    const int64_t made = total - project.units_pending;
    if (made < 0) {
        set_failed(id, fmt::format("adding its units: {} pending of {} in all",
                                   project.units_pending, total));
        return false;
    }
    auto summary = context_.store.unit_summary(id);
    if (!summary.ok()) {
        spdlog::error("project {}: adding its units: {}", id, summary.error().message);
        return false;
    }
    if (summary->queued >= kQueuedAhead) return false;  // enough to do: later
    const int64_t n = std::min(kUnitsPerBatch, project.units_pending);
    auto left = context_.store.add_pending_units(id, project.units_pending,
                                                 make_units(id, *s, made, made + n), now());
    if (!left.ok()) {
        // Another server on the database added this batch: read the count again.
        if (left.error().code == ErrorCode::kConflict) return true;
        if (left.error().code != ErrorCode::kNotFound)
            spdlog::error("project {}: adding its units: {}", id, left.error().message);
        return false;
    }
    on_units_changed();
    if (*left == 0) spdlog::info("project {}: all {} work units added", id, total);
    return *left > 0;
}

}  // namespace yafrid
