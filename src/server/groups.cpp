// Render groups (see groups.h).
#include "server/groups.h"

#include "util/hash.h"

namespace yafrid {

namespace {

bool is_admin(const Principal& me) { return me.role == Role::kAdministrator; }

}  // namespace

Result<GroupRecord> Groups::group(const std::string& id) {
    auto g = store_.get_group(id);
    if (!g.ok()) return g.error();
    if (!g->has_value()) return make_error(ErrorCode::kNotFound, "no group '{}'", id);
    return std::move(**g);
}

Result<GroupRecord> Groups::owned(const Principal& me, const std::string& id) {
    auto g = group(id);
    if (!g.ok()) return g;
    if (g->owner_id != me.user_id && !is_admin(me))
        return make_error(ErrorCode::kPermission, "only the owner of group '{}' may do that",
                          g->name);
    return g;
}

Result<GroupRecord> Groups::create(const Principal& me, const std::string& name) {
    if (!valid_name(name))
        return make_error(ErrorCode::kInvalidArgument,
                          "group.name '{}': expected 1-64 letters, digits, '.', '-' or '_'", name);
    GroupRecord g{"grp-" + random_token(6), name, me.user_id, clock_()};
    YAFRID_TRY(store_.create_group(g));
    return g;
}

Result<std::vector<Groups::View>> Groups::of(const Principal& me) {
    auto gs = store_.groups_of(me.user_id);
    if (!gs.ok()) return gs.error();
    std::vector<View> out;
    for (GroupRecord& g : *gs) {
        auto ms = store_.members(g.id);
        if (!ms.ok()) return ms.error();
        View v{std::move(g), {}};
        for (GroupMember& m : *ms)
            if (v.group.owner_id == me.user_id || m.state == MemberState::kActive ||
                m.user_id == me.user_id)
                v.members.push_back(std::move(m));
        out.push_back(std::move(v));
    }
    return out;
}

Status Groups::invite(const Principal& me, const std::string& group_id, const std::string& user) {
    auto g = owned(me, group_id);
    if (!g.ok()) return g.error();
    auto u = accounts_.user_by_name(user);
    if (!u.ok()) return u.error();
    if (u->role == Role::kAdministrator)
        return make_error(ErrorCode::kInvalidArgument,
                          "user '{}' is an administrator, who sees every group already", user);
    auto m = store_.membership(group_id, u->id);
    if (!m.ok()) return m.error();
    // Inviting someone who asked to join lets them in.
    MemberState state = *m == std::optional<MemberState>(MemberState::kRequested) ||
                                *m == std::optional<MemberState>(MemberState::kActive)
                            ? MemberState::kActive
                            : MemberState::kInvited;
    return store_.set_member(group_id, u->id, state);
}

Result<MemberState> Groups::join(const Principal& me, const std::string& group_id) {
    auto g = group(group_id);
    if (!g.ok()) return g.error();
    if (g->owner_id == me.user_id)
        return make_error(ErrorCode::kConflict, "you own group '{}'", g->name);
    auto m = store_.membership(group_id, me.user_id);
    if (!m.ok()) return m.error();
    MemberState state = m->has_value() && **m != MemberState::kRequested ? MemberState::kActive
                                                                         : MemberState::kRequested;
    YAFRID_TRY(store_.set_member(group_id, me.user_id, state));
    return state;
}

Status Groups::approve(const Principal& me, const std::string& group_id, const std::string& user) {
    auto g = owned(me, group_id);
    if (!g.ok()) return g.error();
    auto u = accounts_.user_by_name(user);
    if (!u.ok()) return u.error();
    auto m = store_.membership(group_id, u->id);
    if (!m.ok()) return m.error();
    if (*m != std::optional<MemberState>(MemberState::kRequested))
        return make_error(ErrorCode::kConflict, "user '{}' has not asked to join group '{}'", user,
                          g->name);
    return store_.set_member(group_id, u->id, MemberState::kActive);
}

Status Groups::leave(const Principal& me, const std::string& group_id) {
    auto g = group(group_id);
    if (!g.ok()) return g.error();
    auto gone = store_.remove_member(group_id, me.user_id);
    if (!gone.ok()) return gone.error();
    if (!*gone) return make_error(ErrorCode::kNotFound, "you are not in group '{}'", g->name);
    return {};
}

Status Groups::remove(const Principal& me, const std::string& group_id, const std::string& user) {
    auto g = owned(me, group_id);
    if (!g.ok()) return g.error();
    auto u = accounts_.user_by_name(user);
    if (!u.ok()) return u.error();
    auto gone = store_.remove_member(group_id, u->id);
    if (!gone.ok()) return gone.error();
    if (!*gone)
        return make_error(ErrorCode::kNotFound, "user '{}' is not in group '{}'", user, g->name);
    return {};
}

Status Groups::may_submit(const Principal& me, const std::string& group_id) {
    auto g = group(group_id);
    if (!g.ok()) return g.error();
    if (g->owner_id == me.user_id || is_admin(me)) return {};
    auto m = store_.membership(group_id, me.user_id);
    if (!m.ok()) return m.error();
    if (*m != std::optional<MemberState>(MemberState::kActive))
        return make_error(ErrorCode::kPermission, "you are not a member of group '{}'", g->name);
    return {};
}

Result<std::set<std::string>> Groups::visible(const Principal& me) {
    auto gs = store_.groups_of(me.user_id);
    if (!gs.ok()) return gs.error();
    std::set<std::string> out;
    for (const GroupRecord& g : *gs) {
        if (g.owner_id == me.user_id) {
            out.insert(g.id);
            continue;
        }
        auto m = store_.membership(g.id, me.user_id);
        if (!m.ok()) return m.error();
        if (*m == std::optional<MemberState>(MemberState::kActive)) out.insert(g.id);
    }
    return out;
}

}  // namespace yafrid
