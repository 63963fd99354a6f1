// Routes: a provider's result for a work unit (the float tile, with what it measured) and its
// report that it could not render one.
#include <spdlog/spdlog.h>

#include "server/http/codecs.h"
#include "server/http/routes.h"
#include "util/hash.h"
#include "util/parse.h"

namespace yafrid {

namespace {

constexpr double kMaxSeconds = 1e7;  // a render of more than ~4 months is a lie

Result<int64_t> unit_id_of(HttpRequest& req) {
    return parse_integer(req.params["id"], "unit id (path)", 1, int64_t(1) << 53);
}

Result<RenderReport> report_of(const HttpRequest& req) {
    RenderReport r;
    for (auto [header, out] : {std::pair{"x-render-seconds", &r.render_seconds},
                               std::pair{"x-cpu-seconds", &r.cpu_seconds}}) {
        std::string v = req.header(header);
        if (v.empty()) continue;
        auto x = parse_number(v, fmt::format("header {}", header), 0, kMaxSeconds);
        if (!x.ok()) return x.error();
        *out = *x;
    }
    r.photon_map = req.header("x-photon-map");
    if (!r.photon_map.empty() && !is_sha256_hex(r.photon_map))
        return make_error(ErrorCode::kInvalidArgument,
                          "header X-Photon-Map: expected the SHA-256 of a photon map (64 "
                          "lower-case hex digits)");
    std::string used = req.header("x-render-params");
    if (!used.empty()) {
        auto j = parse_json(used, "header X-Render-Params");
        if (!j.ok()) return j.error();
        auto p = used_params_from_json(*j, "header X-Render-Params");
        if (!p.ok()) return p.error();
        r.used = *p;
    }
    return r;
}

}  // namespace

void add_unit_routes(RouteTable& table, Distributor& d) {
    table.add_upload(
        "PUT", "/api/v1/units/{id}/result", Access::kProviderInHeader, [&d](Call& call) {
            auto unit = unit_id_of(call.request);
            if (!unit.ok()) return call.respond(HttpResponse::from_error(unit.error()));
            auto report = report_of(call.request);
            if (!report.ok()) return call.respond(HttpResponse::from_error(report.error()));
            std::string checksum = call.request.header("x-checksum");
            if (!is_sha256_hex(checksum))
                return call.respond(
                    HttpResponse::error(400, "invalid_argument",
                                        "header X-Checksum: expected the SHA-256 of the body"));
            auto next = query_integer(call.request, "next", 0, 1, 0);
            if (!next.ok()) return call.respond(HttpResponse::from_error(next.error()));
            UnitUpload upload{call.provider.id, *unit, std::move(call.request.body), checksum,
                              *report};
            auto c = d.submit_result(upload);
            if (!c.ok()) return call.respond(HttpResponse::from_error(c.error()));
            json answer = {{"status", *c == CompleteOutcome::kAccepted ? "accepted" : "duplicate"}};
            if (*next == 0) return call.respond(ok_json(answer));
            // ?next=1: the machine's next unit in the same answer (one request a unit, not two),
            // or null (it then long-polls). The result is stored whatever the lease does.
            d.request_work(
                call.provider.id, 0,
                [respond = call.respond, answer = std::move(answer),
                 provider = call.provider.id](Result<std::optional<WorkAssignment>> work) mutable {
                    if (!work.ok())
                        spdlog::warn("provider {}: no next unit with its result: {}", provider,
                                     work.error().message);
                    answer["next"] =
                        work.ok() && work->has_value() ? to_json(**work) : json(nullptr);
                    respond(ok_json(answer));
                });
        });
    table.add("POST", "/api/v1/units/{id}/fail", Access::kProviderInHeader, [&d](Call& call) {
        auto unit = unit_id_of(call.request);
        if (!unit.ok()) return call.respond(HttpResponse::from_error(unit.error()));
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto report = failure_report_from_json(*j);
        if (!report.ok()) return call.respond(HttpResponse::from_error(report.error()));
        auto f = d.fail(call.provider.id, *unit, report->lease, report->error);
        if (!f.ok()) return call.respond(HttpResponse::from_error(f.error()));
        const char* names[] = {"requeued", "provider_blocklisted", "project_failed", "stale"};
        call.respond(ok_json({{"outcome", names[int(*f)]}}));
    });
}

}  // namespace yafrid
