// Routes: the file pool's blobs, by SHA-256.
#include "server/http/routes.h"
#include "util/hash.h"

namespace yafrid {

void add_blob_routes(RouteTable& table, Pool& pool, Distributor& d) {
    // Clients upload their scenes' files; provider machines download the files of the unit they
    // hold, and nothing else.
    table.add_upload("PUT", "/api/v1/blobs/{hash}", Access::kClient, [&pool](Call& call) {
        const std::string& hash = call.request.params["hash"];
        if (!is_sha256_hex(hash))
            return call.respond(HttpResponse::error(
                400, "invalid_argument",
                "'" + hash + "' is not a SHA-256 hash (64 lower-case hex digits)"));
        auto h = pool.put(call.request.body, hash);
        if (!h.ok()) return call.respond(HttpResponse::from_error(h.error()));
        call.respond(ok_json({{"hash", *h}, {"size", call.request.body.size()}}, 201));
    });
    table.add("GET", "/api/v1/blobs/{hash}", Access::kProviderInHeader, [&d](Call& call) {
        auto data = d.scene_blob(call.provider.id, call.request.params["hash"]);
        if (!data.ok()) return call.respond(HttpResponse::from_error(data.error()));
        HttpResponse r;
        r.content_type = "application/octet-stream";
        r.body = std::move(data.value());
        call.respond(std::move(r));
    });
    table.add("POST", "/api/v1/blobs/missing", Access::kClient, [&pool](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        if (!j->is_object() || !j->contains("hashes") || !(*j)["hashes"].is_array())
            return call.respond(
                HttpResponse::error(400, "invalid_argument", "expected {\"hashes\": [...]}"));
        json missing = json::array();
        for (const json& h : (*j)["hashes"]) {
            if (!h.is_string())
                return call.respond(
                    HttpResponse::error(400, "invalid_argument", "hashes: expected strings"));
            // A blob the client will count on is touched: the garbage collector's grace starts
            // again, so it is still there when the project comes.
            if (!pool.contains(h.get<std::string>()))
                missing.push_back(h);
            else
                pool.touch(h.get<std::string>());
        }
        call.respond(ok_json({{"missing", missing}}));
    });
}

}  // namespace yafrid
