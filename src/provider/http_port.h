// The provider's GridPort over HTTP (libcurl): the server's API as docs/api.yaml describes it.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include "grid/http_client.h"
#include "provider/machine.h"

namespace yafrid {

class HttpGridPort : public GridPort {
  public:
    // `stop` aborts requests in flight (long polls) when it becomes true, and `pause` (if given)
    // the long poll for work. `account_token` is the provider account's API token, which
    // registers machines; the machine then calls with the id and token its registration gave it.
    HttpGridPort(const std::string& server, int poll_seconds, const std::atomic<bool>& stop,
                 std::string account_token, const ClientTls& tls = {},
                 const std::atomic<bool>* pause = nullptr);

    Result<std::pair<PortReply, std::optional<Registered>>> register_provider(
        const ProviderRegistration& registration) override;
    Result<std::pair<PortReply, std::optional<WorkAssignment>>> request_work(int wait_s) override;
    Result<std::pair<PortReply, std::optional<WorkAssignment>>> upload(const WorkAssignment& w,
                                                                       const std::string& tile,
                                                                       const RenderReport& report,
                                                                       bool want_next) override;
    Result<PortReply> report_failure(const WorkAssignment& w, const std::string& error) override;
    Result<std::optional<bool>> heartbeat(const WorkAssignment& w, double speed) override;
    Result<PortReply> leave() override;
    Result<std::pair<PortReply, std::optional<CallForProposals>>> request_call(
        int wait_s, const std::atomic<bool>& abort) override;
    Result<PortReply> send_bids(const BidSet& bids) override;

    // Downloads a file of the scene of the unit this machine holds (GET /blobs/{hash}).
    Result<ClientResponse> download_blob(const std::string& hash, const std::string& file);

    // A GET with the provider account's token (the machine's own figures, for its page); it
    // gives up once the stop or *abort is set.
    Result<ClientResponse> account_get(const std::string& path,
                                       const std::atomic<bool>* abort = nullptr);

    // The id and token, read together (the bidder runs while the machine may register again).
    std::pair<std::string, std::string> identity() const;
    const std::string& server() const { return server_; }

  private:
    Result<PortReply> call(HttpClient& c, const std::string& method, const std::string& path,
                           const std::string& body, const std::string& type,
                           std::map<std::string, std::string> headers = {});

    std::string server_;
    std::string account_token_;
    const std::atomic<bool>* stop_;
    mutable std::mutex identity_mutex_;
    std::string id_, token_;
    HttpClient poll_client_;     // the long polls for work, which a stop or a pause aborts
    HttpClient client_;          // uploads, failure reports, leaving: they go on after a stop
    std::string last_body_;      // of the last call() on client_
    std::mutex hb_mutex_;        // guards hb_client_
    HttpClient hb_client_;       // heartbeats, while the machine's thread renders
    std::mutex blob_mutex_;      // guards blob_client_
    HttpClient blob_client_;     // scene downloads
    std::mutex bid_mutex_;       // guards bid_client_
    HttpClient bid_client_;      // calls for proposals and bids, from the bidder's thread
    std::mutex account_mutex_;   // guards account_client_
    HttpClient account_client_;  // the page's figures, with the account's token
};

}  // namespace yafrid
