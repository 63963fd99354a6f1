// Live updates for the web interface: server-sent event streams of a project (its figures and its
// units as they change) or of a user's project list. The Distributor says "something changed";
// one thread then reads what the streams show and sends each only what differs from what it
// sent last, at most every `min_interval_ms`.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "net/http_server.h"
#include "server/accounts.h"
#include "server/distributor.h"
#include "server/groups.h"

namespace yafrid {

struct LiveSettings {
    int64_t min_interval_ms = 200;  // between two reads of the store for the streams
    int64_t recheck_ms = 5000;      // read again even if nobody said anything changed
    int64_t keepalive_ms = 15000;   // a comment line on idle streams (and sign-in checked)
    size_t max_streams_per_user = 16;
    size_t max_streams = 1024;
    // A stream ends after this long (the browser reconnects at once, which lets a proxy or a
    // load balancer move it); a client may ask for less.
    int64_t stream_lifetime_ms = 300000;
};

class LiveUpdates {
  public:
    LiveUpdates(Distributor& d, Groups& groups, Accounts& accounts, LiveSettings settings = {});
    ~LiveUpdates();
    LiveUpdates(const LiveUpdates&) = delete;
    LiveUpdates& operator=(const LiveUpdates&) = delete;

    // Whether `who` may open one more stream (kExhausted over the per-user or total limit).
    Status may_open(const Principal& who) const;
    // Streams `project_id` (the caller checked it may see it), or with an empty id the projects
    // `who` sees. The first event carries the whole state.
    // The stream ends after `lifetime_ms` (0: the settings' stream_lifetime_ms).
    void add(const Principal& who, const std::string& project_id,
             std::shared_ptr<EventStream> stream, int64_t lifetime_ms = 0);
    const LiveSettings& settings() const { return settings_; }
    // Something changed (any thread, cheap): the streams are brought up to date soon.
    void changed();
    // Closes every stream and ends the thread. Idempotent.
    void stop();
    size_t streams() const;

  private:
    struct Subscriber;
    void run();
    size_t open_streams_of(const std::string& user_id) const;  // mutex_ held
    // Sends what changed; false when the stream is done (closed, signed out, project gone).
    bool update(Subscriber& s, bool keepalive);
    bool update_project(Subscriber& s);
    bool update_list(Subscriber& s);

    Distributor& d_;
    Groups& groups_;
    Accounts& accounts_;
    LiveSettings settings_;

    mutable std::mutex mutex_;
    std::condition_variable cv_;
    std::list<std::shared_ptr<Subscriber>> subscribers_;
    bool dirty_ = false, stopping_ = false;
    std::thread thread_;
};

}  // namespace yafrid
