// Routes: a provider's result for a work unit (the float tile, with what it measured) and its
// report that it could not render one.
#include <spdlog/spdlog.h>

#include "server/http/codecs.h"
#include "server/http/routes.h"
#include "util/hash.h"
#include "util/parse.h"

namespace yafrid {

namespace {

Result<int64_t> unit_id_of(HttpRequest& req) {
    return parse_integer(req.params["id"], "unit id (path)", 1, int64_t(1) << 53);
}

Result<RenderReport> report_of(const HttpRequest& req) {
    RenderReport r;
    for (auto [header, out] : {std::pair{"x-render-seconds", &r.render_seconds},
                               std::pair{"x-cpu-seconds", &r.cpu_seconds}}) {
        std::string v = req.header(header);
        if (v.empty()) continue;
        auto x = parse_number(v, fmt::format("header {}", header), 0, kMaxReportedSeconds);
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

// One result's answer in a batch: its status, or its error as an error answer would say it.
json batch_entry(int64_t unit, const Result<CompleteOutcome>& r) {
    if (r.ok())
        return {{"unit", unit},
                {"status", *r == CompleteOutcome::kAccepted ? "accepted" : "duplicate"}};
    std::string message = r.error().message;
    if (r.error().code == ErrorCode::kIo || r.error().code == ErrorCode::kInternal) {
        spdlog::error("result of unit {}: {}", unit, message);
        message = "the server failed on this result (its log says why)";
    }
    return {{"unit", unit},
            {"status", "error"},
            {"error", {{"code", error_code_name(r.error().code)}, {"message", message}}}};
}

}  // namespace

void add_unit_routes(RouteTable& table, Distributor& d) {
    // Several results at once, and the machine's next units in the answer: for machines that
    // take small units, one request and one commit for many.
    table.add_upload(
        "POST", "/api/v1/providers/{id}/results", Access::kProviderInPath, [&d](Call& call) {
            auto next = query_integer(call.request, "next", 0, kMaxResultBatch, 0);
            if (!next.ok()) return call.respond(HttpResponse::from_error(next.error()));
            auto uploads = result_batch_from_body(call.provider.id, call.request.body);
            if (!uploads.ok()) return call.respond(HttpResponse::from_error(uploads.error()));
            call.request.body.clear();
            auto done = d.submit_results(*uploads, int(*next));
            if (!done.ok()) return call.respond(HttpResponse::from_error(done.error()));
            json results = json::array();
            for (size_t i = 0; i < uploads->size(); ++i)
                results.push_back(batch_entry((*uploads)[i].unit_id, done->results[i]));
            json next_units = json::array();
            for (const WorkAssignment& w : done->next) next_units.push_back(to_json(w));
            call.respond(
                ok_json({{"results", std::move(results)}, {"next", std::move(next_units)}}));
        });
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
