// Render groups: a client makes a group and adds members (clients and provider accounts) by
// invitation or by approving a join request; members leave, the owner removes them. A project
// submitted to a group is rendered only by the machines of the group's provider members (the
// store's lease query enforces it) and is visible, read-only, to its client members.
#pragma once

#include <functional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "server/accounts.h"
#include "server/store/store.h"

namespace yafrid {

class Groups {
  public:
    Groups(Store& store, Accounts& accounts, std::function<int64_t()> clock)
        : store_(store), accounts_(accounts), clock_(std::move(clock)) {}

    struct View {
        GroupRecord group;
        std::vector<GroupMember> members;  // the owner sees all; others the active ones
    };
    // A client's (or an administrator's) new group: 1-64 letters, digits, '.', '-', '_'.
    Result<GroupRecord> create(const Principal& me, const std::string& name);
    Result<std::vector<View>> of(const Principal& me);
    // The owner (or an administrator) invites a user by name; a request becomes membership.
    Status invite(const Principal& me, const std::string& group_id, const std::string& user);
    // Accepts an invitation, or asks to join.
    Result<MemberState> join(const Principal& me, const std::string& group_id);
    Status approve(const Principal& me, const std::string& group_id, const std::string& user);
    Status leave(const Principal& me, const std::string& group_id);
    Status remove(const Principal& me, const std::string& group_id, const std::string& user);

    // Whether `me` may submit a project to the group (its owner or an active member).
    Status may_submit(const Principal& me, const std::string& group_id);
    // The groups whose projects `me` may see: owned or active member.
    Result<std::set<std::string>> visible(const Principal& me);

  private:
    Result<GroupRecord> group(const std::string& id);
    Result<GroupRecord> owned(const Principal& me, const std::string& id);

    Store& store_;
    Accounts& accounts_;
    std::function<int64_t()> clock_;
};

}  // namespace yafrid
