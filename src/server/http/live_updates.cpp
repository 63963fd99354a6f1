// LiveUpdates (see live_updates.h).
#include "server/http/live_updates.h"

#include <spdlog/spdlog.h>

#include <chrono>

#include "server/http/codecs.h"

namespace yafrid {

namespace {

constexpr size_t kUnitsPerEvent = 256;  // ~120 KiB
constexpr size_t kProjectsPerEvent = 64;

std::string dump(const json& j) {
    // Names and errors may hold text that is not UTF-8: replace rather than throw.
    return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

// What a project's summary says, without the figures that move with the clock alone.
std::string summary_digest(json summary) {
    summary.erase("wall_seconds");
    summary.erase("speedup");
    return dump(summary);
}

}  // namespace

struct LiveUpdates::Subscriber {
    Principal who;
    std::string project_id;  // empty: the list of projects `who` sees
    std::shared_ptr<EventStream> stream;
    std::string summary;                       // project streams: the digest last sent
    std::map<int64_t, std::string> units;      // project streams: each unit as last sent
    std::map<std::string, std::string> shown;  // list streams: each project's digest
    bool first = true;
    bool done = false;
    std::chrono::steady_clock::time_point ends;
};

LiveUpdates::LiveUpdates(Distributor& d, Groups& groups, Accounts& accounts, LiveSettings settings)
    : d_(d), groups_(groups), accounts_(accounts), settings_(settings) {
    thread_ = std::thread([this] { run(); });
}

LiveUpdates::~LiveUpdates() { stop(); }

Status LiveUpdates::may_open(const Principal& who) const {
    std::lock_guard<std::mutex> lock(mutex_);
    size_t mine = open_streams_of(who.user_id);
    if (mine >= settings_.max_streams_per_user)
        return make_error(ErrorCode::kExhausted,
                          "{} live-update streams are open for '{}' already (close a page)", mine,
                          who.name);
    if (subscribers_.size() >= settings_.max_streams)
        return make_error(ErrorCode::kExhausted, "the server has {} live-update streams open",
                          subscribers_.size());
    return {};
}

void LiveUpdates::add(const Principal& who, const std::string& project_id,
                      std::shared_ptr<EventStream> stream, int64_t lifetime_ms) {
    auto s = std::make_shared<Subscriber>();
    s->ends =
        std::chrono::steady_clock::now() +
        std::chrono::milliseconds(lifetime_ms > 0 ? lifetime_ms : settings_.stream_lifetime_ms);
    s->who = who;
    s->project_id = project_id;
    s->stream = std::move(stream);
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return s->stream->close();
    // may_open() was asked before the answer went out; others may have come in between.
    if (open_streams_of(who.user_id) >= settings_.max_streams_per_user ||
        subscribers_.size() >= settings_.max_streams) {
        s->stream->send("error", dump({{"error", "too many live-update streams are open"}}));
        return s->stream->close();
    }
    subscribers_.push_back(std::move(s));
    dirty_ = true;
    cv_.notify_all();
}

size_t LiveUpdates::open_streams_of(const std::string& user_id) const {
    size_t n = 0;
    for (const auto& s : subscribers_)
        if (s->who.user_id == user_id && s->stream->open()) ++n;
    return n;
}

void LiveUpdates::changed() {
    std::lock_guard<std::mutex> lock(mutex_);
    // Every lease and every result lands here (thousands a second on a busy server): the thread
    // is woken only on the first change since its last pass, and only if a stream is open
    // (add() wakes it for a new one). A wake is a system call, and this VM's dearest kind.
    if (dirty_) return;
    dirty_ = true;
    if (!subscribers_.empty()) cv_.notify_all();
}

void LiveUpdates::stop() {
    std::list<std::shared_ptr<Subscriber>> subs;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stopping_ && !thread_.joinable()) return;
        stopping_ = true;
        cv_.notify_all();
    }
    if (thread_.joinable()) thread_.join();
    {
        std::lock_guard<std::mutex> lock(mutex_);
        subs.swap(subscribers_);
    }
    for (auto& s : subs) s->stream->close();
}

size_t LiveUpdates::streams() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return subscribers_.size();
}

void LiveUpdates::run() {
    using Clock = std::chrono::steady_clock;
    auto last_keepalive = Clock::now();
    std::unique_lock<std::mutex> lock(mutex_);
    while (!stopping_) {
        auto wake = Clock::now() + std::chrono::milliseconds(settings_.recheck_ms);
        for (const auto& s : subscribers_) wake = std::min(wake, s->ends);
        cv_.wait_until(lock, wake, [&] { return stopping_ || dirty_; });
        if (stopping_) break;
        dirty_ = false;
        std::vector<std::shared_ptr<Subscriber>> subs(subscribers_.begin(), subscribers_.end());
        lock.unlock();
        bool keepalive =
            Clock::now() - last_keepalive >= std::chrono::milliseconds(settings_.keepalive_ms);
        if (keepalive) last_keepalive = Clock::now();
        for (auto& s : subs) {
            if (Clock::now() >= s->ends) {
                s->done = true;
                s->stream->close();
                continue;
            }
            bool go_on = false;
            try {
                go_on = update(*s, keepalive);
            } catch (const std::exception& e) {
                spdlog::error("live updates: {}", e.what());
            }
            if (!go_on) {
                s->done = true;
                s->stream->close();
            }
        }
        lock.lock();
        subscribers_.remove_if([](const auto& s) { return s->done || !s->stream->open(); });
        // At most one round of reads per interval, however often things change.
        cv_.wait_for(lock, std::chrono::milliseconds(settings_.min_interval_ms),
                     [&] { return stopping_; });
    }
}

bool LiveUpdates::update(Subscriber& s, bool keepalive) {
    if (!s.stream->open()) return false;
    if (keepalive) {
        auto signed_in = accounts_.still_signed_in(s.who);
        if (signed_in.ok() && !*signed_in) {
            s.stream->send("signed-out", "{}");
            return false;
        }
        if (!s.stream->comment("keepalive")) return false;
    }
    return s.project_id.empty() ? update_list(s) : update_project(s);
}

bool LiveUpdates::update_project(Subscriber& s) {
    auto p = d_.project(s.project_id);
    if (!p.ok()) {
        if (p.error().code != ErrorCode::kNotFound) return true;  // the store's trouble: later
        s.stream->send("gone", dump({{"id", s.project_id}}));
        return false;
    }
    const Principal& me = s.who;
    if (me.role != Role::kAdministrator && p->project.owner_id != me.user_id) {
        // A group member's view ends when it leaves the group.
        auto visible = groups_.visible(me);
        if (!visible.ok()) return true;
        if (!visible->count(p->project.group_id)) {
            s.stream->send("gone", dump({{"id", s.project_id}}));
            return false;
        }
    }
    json summary = to_json(*p);
    std::string digest = summary_digest(summary);
    if (digest != s.summary) {
        if (!s.stream->send("project", dump(summary))) return false;
        s.summary = std::move(digest);
    }
    // In events of at most kUnitsPerEvent units: a large project's first state stays within the
    // stream's backlog however many units it has.
    json changed = json::array();
    for (const UnitRecord& u : p->units) {
        json j = to_json(u);
        std::string text = dump(j);
        std::string& last = s.units[u.id];
        if (text == last) continue;
        last = std::move(text);
        changed.push_back(std::move(j));
        if (changed.size() == kUnitsPerEvent) {
            if (!s.stream->send("units", dump({{"units", changed}}))) return false;
            changed = json::array();
        }
    }
    if (!changed.empty() && !s.stream->send("units", dump({{"units", changed}}))) return false;
    return true;
}

bool LiveUpdates::update_list(Subscriber& s) {
    const Principal& me = s.who;
    bool admin = me.role == Role::kAdministrator;
    std::set<std::string> visible;
    if (!admin) {
        auto v = groups_.visible(me);
        if (!v.ok()) return true;
        visible = std::move(v.value());
    }
    auto ps = d_.list_projects(admin ? "" : me.user_id, visible);
    if (!ps.ok()) return true;
    json changed = json::array(), removed = json::array();
    std::set<std::string> seen;
    for (const ProjectStatus& p : *ps) {
        json summary = to_json(p);
        std::string digest = summary_digest(summary);
        seen.insert(p.project.id);
        std::string& last = s.shown[p.project.id];
        if (digest == last) continue;
        last = std::move(digest);
        changed.push_back(std::move(summary));
        if (changed.size() == kProjectsPerEvent) {
            if (!s.stream->send("projects",
                                dump({{"changed", changed}, {"removed", json::array()}})))
                return false;
            s.first = false;
            changed = json::array();
        }
    }
    for (auto it = s.shown.begin(); it != s.shown.end();) {
        if (seen.count(it->first)) {
            ++it;
            continue;
        }
        removed.push_back(it->first);
        it = s.shown.erase(it);
    }
    if (changed.empty() && removed.empty() && !s.first) return true;
    s.first = false;
    return s.stream->send("projects", dump({{"changed", changed}, {"removed", removed}}));
}

}  // namespace yafrid
