// The provider's GridPort over HTTP (see http_port.h).
#include "provider/http_port.h"

#include <spdlog/spdlog.h>

#include "util/hash.h"

namespace yafrid {

HttpGridPort::HttpGridPort(const std::string& server, int poll_seconds,
                           const std::atomic<bool>& stop, std::string account_token,
                           const ClientTls& tls, const std::atomic<bool>* pause)
    : server_(server),
      account_token_(std::move(account_token)),
      stop_(&stop),
      poll_client_(server, std::max(120, poll_seconds + 30), tls),
      client_(server, 120, tls),
      hb_client_(server, 10, tls),
      blob_client_(server, 120, tls),
      bid_client_(server, std::max(120, poll_seconds + 30), tls),
      account_client_(server, 10, tls) {
    poll_client_.set_abort_flag(&stop, pause);
    account_client_.set_bearer_token(account_token_);
}

Result<ClientResponse> HttpGridPort::account_get(const std::string& path,
                                                 const std::atomic<bool>* abort) {
    std::lock_guard<std::mutex> lock(account_mutex_);
    account_client_.set_abort_flag(stop_, abort);
    return account_client_.get(path);
}

std::pair<std::string, std::string> HttpGridPort::identity() const {
    std::lock_guard<std::mutex> lock(identity_mutex_);
    return {id_, token_};
}

Result<PortReply> HttpGridPort::call(HttpClient& c, const std::string& method,
                                     const std::string& path, const std::string& body,
                                     const std::string& type,
                                     std::map<std::string, std::string> headers) {
    auto [id, token] = identity();
    c.set_bearer_token(token);
    headers["X-Provider-Id"] = id;
    auto r = c.request(method, path, body, type, headers);
    if (!r.ok()) return r.error();
    PortReply reply{r->status, r->status / 100 == 2 ? std::string() : error_message_of(*r)};
    last_body_ = std::move(r->body);
    return reply;
}

Result<std::pair<PortReply, std::optional<GridPort::Registered>>> HttpGridPort::register_provider(
    const ProviderRegistration& registration) {
    client_.set_bearer_token(account_token_);
    auto r = client_.post_json("/api/v1/providers", to_json(registration).dump());
    if (!r.ok()) return r.error();
    PortReply reply{r->status, r->status == 201 ? std::string() : error_message_of(*r)};
    if (r->status != 201) return std::make_pair(reply, std::optional<Registered>());
    auto j = parse_json(r->body, "registration");
    if (!j.ok()) return j.error();
    if (!j->is_object() || !(*j)["id"].is_string() || !(*j)["token"].is_string())
        return make_error(ErrorCode::kParse, "registration: expected {{\"id\", \"token\"}}");
    Registered out;
    out.id = (*j)["id"].get<std::string>();
    out.lease_seconds = j->value("lease_seconds", 30);
    {
        std::lock_guard<std::mutex> lock(identity_mutex_);
        id_ = out.id;
        token_ = (*j)["token"].get<std::string>();
    }
    return std::make_pair(reply, std::optional<Registered>(out));
}

Result<ClientResponse> HttpGridPort::download_blob(const std::string& hash,
                                                   const std::string& file) {
    auto [id, token] = identity();
    std::lock_guard<std::mutex> lock(blob_mutex_);
    blob_client_.set_bearer_token(token);
    return blob_client_.download("/api/v1/blobs/" + hash, file, {{"X-Provider-Id", id}});
}

Result<std::pair<PortReply, std::optional<WorkAssignment>>> HttpGridPort::request_work(int wait_s) {
    auto reply = call(poll_client_, "POST",
                      fmt::format("/api/v1/providers/{}/work?wait={}", identity().first, wait_s),
                      "{}", "application/json");
    if (!reply.ok()) return reply.error();
    if (reply->status != 200) return std::make_pair(*reply, std::optional<WorkAssignment>());
    auto j = parse_json(last_body_, "work assignment");
    if (!j.ok()) return j.error();
    auto w = work_assignment_from_json(*j);
    if (!w.ok()) return w.error();
    return std::make_pair(*reply, std::optional<WorkAssignment>(std::move(w.value())));
}

Result<std::pair<PortReply, std::optional<WorkAssignment>>> HttpGridPort::upload(
    const WorkAssignment& w, const std::string& tile, const RenderReport& report, bool want_next) {
    std::map<std::string, std::string> headers = {
        {"X-Checksum", sha256_hex(tile)},
        {"X-Render-Seconds", fmt::format("{:.6f}", report.render_seconds)},
        {"X-Cpu-Seconds", fmt::format("{:.6f}", report.cpu_seconds)}};
    if (report.used) headers["X-Render-Params"] = to_json(*report.used).dump();
    if (!report.photon_map.empty()) headers["X-Photon-Map"] = report.photon_map;
    auto reply =
        call(client_, "PUT",
             fmt::format("/api/v1/units/{}/result{}", w.unit_id, want_next ? "?next=1" : ""), tile,
             "application/octet-stream", headers);
    if (!reply.ok()) return reply.error();
    std::optional<WorkAssignment> next;
    if (!want_next || reply->status / 100 != 2) return std::make_pair(*reply, next);
    // The result is in; a next unit the answer garbles is the server's fault, not the result's:
    // the machine is told the upload succeeded and long-polls (the lease runs out).
    auto j = parse_json(last_body_, "upload answer");
    if (j.ok() && j->is_object() && j->contains("next") && !(*j)["next"].is_null()) {
        auto n = work_assignment_from_json((*j)["next"]);
        if (n.ok())
            next = std::move(n.value());
        else
            spdlog::warn("the next unit in the upload's answer: {}", n.error().message);
    }
    return std::make_pair(*reply, std::move(next));
}

Result<PortReply> HttpGridPort::report_failure(const WorkAssignment& w, const std::string& error) {
    json body = {{"lease", w.lease}, {"error", error}};
    return call(client_, "POST", fmt::format("/api/v1/units/{}/fail", w.unit_id), body.dump(),
                "application/json");
}

Result<std::optional<bool>> HttpGridPort::heartbeat(const WorkAssignment& w, double speed) {
    auto [id, token] = identity();
    Heartbeat beat{id, speed, w.unit_id, w.lease};
    std::lock_guard<std::mutex> lock(hb_mutex_);
    hb_client_.set_bearer_token(token);
    auto r = hb_client_.post_json(fmt::format("/api/v1/providers/{}/heartbeat", id),
                                  to_json(beat).dump());
    if (!r.ok()) return r.error();
    if (r->status != 200) return std::optional<bool>();
    auto j = json::parse(r->body, nullptr, false);
    if (j.is_object() && j.contains("lease_valid") && j["lease_valid"].is_boolean())
        return std::optional<bool>(j["lease_valid"].get<bool>());
    return std::optional<bool>();
}

Result<PortReply> HttpGridPort::leave() {
    return call(client_, "POST", fmt::format("/api/v1/providers/{}/leave", identity().first), "{}",
                "application/json");
}

Result<std::pair<PortReply, std::optional<CallForProposals>>> HttpGridPort::request_call(
    int wait_s, const std::atomic<bool>& abort) {
    std::lock_guard<std::mutex> lock(bid_mutex_);
    bid_client_.set_abort_flag(&abort);
    auto [id, token] = identity();
    bid_client_.set_bearer_token(token);
    auto r =
        bid_client_.request("POST", fmt::format("/api/v1/providers/{}/cfp?wait={}", id, wait_s),
                            "{}", "application/json");
    if (!r.ok()) return r.error();
    PortReply reply{r->status, r->status / 100 == 2 ? std::string() : error_message_of(*r)};
    if (r->status != 200) return std::make_pair(reply, std::optional<CallForProposals>());
    auto j = parse_json(r->body, "call for proposals");
    if (!j.ok()) return j.error();
    auto c = call_for_proposals_from_json(*j);
    if (!c.ok()) return c.error();
    return std::make_pair(reply, std::optional<CallForProposals>(std::move(c.value())));
}

Result<PortReply> HttpGridPort::send_bids(const BidSet& bids) {
    std::lock_guard<std::mutex> lock(bid_mutex_);
    auto [id, token] = identity();
    bid_client_.set_bearer_token(token);
    auto r =
        bid_client_.post_json(fmt::format("/api/v1/providers/{}/bids", id), to_json(bids).dump());
    if (!r.ok()) return r.error();
    return PortReply{r->status, r->status / 100 == 2 ? std::string() : error_message_of(*r)};
}

}  // namespace yafrid
