// MAgArRO's contract net on the blackboard: who wins, what is auctioned again, and orphans.
#include "server/sched/blackboard.h"

#include <gtest/gtest.h>

namespace yafrid {
namespace {

AuctionTask task(int64_t unit, double work) {
    return AuctionTask{unit, std::string("p"), work, 0, 0, UnitParams{}, std::string()};
}

// Each agent bids work / speed for every task offered, on top of `ready` seconds of backlog.
BidSet bids_for(const Blackboard::Round& r, const std::string& agent, double speed,
                double ready = 0) {
    BidSet b;
    b.agent = agent;
    b.round = r.id;
    b.ready_s = ready;
    for (const AuctionTask& t : r.tasks) b.bids.push_back(Bid{t.unit_id, t.work / speed});
    return b;
}

TEST(BlackboardTest, CostliestTaskGoesToTheEarliestFinish) {
    Blackboard board;
    board.subscribe("fast", 0);
    board.subscribe("slow", 0);
    for (int i = 1; i <= 6; ++i) board.post(task(i, double(i)));
    ASSERT_TRUE(board.open_round(0));
    auto fast = board.call_for("fast");
    ASSERT_TRUE(fast.has_value());
    // The round offers the costliest tasks first.
    EXPECT_EQ(fast->tasks.front().unit_id, 6);
    ASSERT_TRUE(board.bid(bids_for(*fast, "fast", 2.0)).ok());
    EXPECT_TRUE(board.close_round_if_due(0).empty());  // slow has not bid, window open
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("slow"), "slow", 1.0)).ok());
    std::vector<Award> awards = board.close_round_if_due(0);  // everyone bid: closes at once
    ASSERT_EQ(awards.size(), 2u);
    EXPECT_EQ(awards[0].unit_id, 6);
    EXPECT_EQ(awards[0].agent, "fast");
    EXPECT_DOUBLE_EQ(awards[0].finish_s, 3.0);
    // fast has no room left (one award ahead), so the next costliest goes to slow.
    EXPECT_EQ(awards[1].unit_id, 5);
    EXPECT_EQ(awards[1].agent, "slow");
    EXPECT_EQ(board.open_tasks(), 4u);  // the rest stays on the board
    EXPECT_EQ(board.take_award("fast"), std::optional<int64_t>(6));
    EXPECT_FALSE(board.holds(6));
}

TEST(BlackboardTest, BacklogCountsInTheBid) {
    BlackboardOptions o;
    o.awards_ahead = 2;
    Blackboard board(o);
    board.subscribe("busy-fast", 0);
    board.subscribe("idle-slow", 0);
    board.post(task(1, 4.0));
    ASSERT_TRUE(board.open_round(0));
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("busy-fast"), "busy-fast", 4.0, 10.0)).ok());
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("idle-slow"), "idle-slow", 1.0, 0.0)).ok());
    std::vector<Award> awards = board.close_round_if_due(0);
    ASSERT_EQ(awards.size(), 1u);
    EXPECT_EQ(awards[0].agent, "idle-slow");  // 0 + 4 s beats 10 + 1 s
}

TEST(BlackboardTest, TasksWonInTheSameRoundAddToTheAgentsFinish) {
    BlackboardOptions o;
    o.awards_ahead = 4;
    Blackboard board(o);
    board.subscribe("a", 0);
    board.subscribe("b", 0);
    for (int i = 1; i <= 4; ++i) board.post(task(i, 2.0));
    ASSERT_TRUE(board.open_round(0));
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("a"), "a", 1.0)).ok());
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("b"), "b", 1.0)).ok());
    std::vector<Award> awards = board.close_round_if_due(0);
    ASSERT_EQ(awards.size(), 4u);
    EXPECT_EQ(board.awards_of("a").size(), 2u);
    EXPECT_EQ(board.awards_of("b").size(), 2u);
    EXPECT_DOUBLE_EQ(awards[3].finish_s, 4.0);
}

TEST(BlackboardTest, RoundClosesAtItsWindowAndLateBidsLose) {
    BlackboardOptions o;
    o.bid_window_ms = 100;
    Blackboard board(o);
    board.subscribe("quick", 0);
    board.subscribe("silent", 0);
    board.post(task(1, 1.0));
    ASSERT_TRUE(board.open_round(1000));
    auto r = board.call_for("quick");
    ASSERT_TRUE(board.bid(bids_for(*r, "quick", 1.0)).ok());
    EXPECT_TRUE(board.close_round_if_due(1099).empty());
    std::vector<Award> awards = board.close_round_if_due(1100);
    ASSERT_EQ(awards.size(), 1u);
    EXPECT_EQ(awards[0].agent, "quick");
    Status late = board.bid(bids_for(*r, "silent", 10.0));
    ASSERT_FALSE(late.ok());
    EXPECT_EQ(late.error().code, ErrorCode::kNotFound);
    EXPECT_NE(late.error().message.find("not open"), std::string::npos);
}

TEST(BlackboardTest, UnawardedTasksAreAuctionedAgain) {
    BlackboardOptions o;
    o.bid_window_ms = 50;
    Blackboard board(o);
    board.subscribe("a", 0);
    board.post(task(7, 1.0));
    ASSERT_TRUE(board.open_round(0));
    EXPECT_TRUE(board.close_round_if_due(50).empty());  // nobody bid
    EXPECT_EQ(board.open_tasks(), 1u);
    ASSERT_TRUE(board.open_round(60));
    auto r = board.call_for("a");
    ASSERT_TRUE(r.has_value());
    EXPECT_EQ(r->tasks[0].unit_id, 7);
}

TEST(BlackboardTest, LeavingOrSilentAgentsAwardsAreOrphansAuctionedAgain) {
    Blackboard board;
    board.subscribe("a", 0);
    board.subscribe("b", 0);
    board.post(task(1, 1.0));
    board.post(task(2, 2.0));
    ASSERT_TRUE(board.open_round(0));
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("a"), "a", 1.0)).ok());
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("b"), "b", 1.0)).ok());
    ASSERT_EQ(board.close_round_if_due(0).size(), 2u);
    EXPECT_EQ(board.open_tasks(), 0u);
    EXPECT_EQ(board.unsubscribe("a"), std::vector<int64_t>{2});
    EXPECT_EQ(board.open_tasks(), 1u);
    board.subscribe("a2", 5000);
    // b has not been heard of since 0.
    EXPECT_EQ(board.expire_agents(5000, 1000), std::vector<int64_t>{1});
    EXPECT_FALSE(board.subscribed("b"));
    EXPECT_EQ(board.open_tasks(), 2u);
}

TEST(BlackboardTest, ExcludedAgentIsNeitherOfferedNorAwardedTheTask) {
    BlackboardOptions o;
    o.awards_ahead = 2;
    Blackboard board(o);
    board.subscribe("a", 0);
    board.subscribe("b", 0);
    board.post(task(1, 1.0));
    board.post(task(2, 0.5));
    board.exclude(1, "a");
    ASSERT_TRUE(board.open_round(0));
    auto r = board.call_for("a");
    ASSERT_TRUE(r.has_value());
    ASSERT_EQ(r->tasks.size(), 1u);  // only the task it may take
    EXPECT_EQ(r->tasks[0].unit_id, 2);
    // a bids for both anyway, much faster than b: it still cannot win task 1.
    ASSERT_TRUE(board.bid(BidSet{"a", board.round()->id, 0, {Bid{1, 0.1}, Bid{2, 0.1}}}).ok());
    ASSERT_TRUE(board.bid(BidSet{"b", board.round()->id, 0, {Bid{1, 5.0}}}).ok());
    std::vector<Award> awards = board.close_round_if_due(0);
    ASSERT_EQ(awards.size(), 2u);
    EXPECT_EQ(awards[0].unit_id, 1);
    EXPECT_EQ(awards[0].agent, "b");
    EXPECT_EQ(awards[1].agent, "a");
}

TEST(BlackboardTest, TasksNoAgentMayTakeDoNotBlockTheOthers) {
    Blackboard board;
    board.subscribe("a", 0);
    // Five costly tasks of a project that blocklisted a, then a cheap one a may take.
    for (int i = 1; i <= 5; ++i) {
        board.post(task(i, 10.0));
        board.exclude(i, "a");
    }
    board.post(task(6, 1.0));
    ASSERT_TRUE(board.open_round(0));
    auto r = board.call_for("a");
    ASSERT_TRUE(r.has_value());
    ASSERT_EQ(r->tasks.size(), 1u);
    EXPECT_EQ(r->tasks[0].unit_id, 6);
    // With nothing it may take, no round opens for it at all.
    Blackboard only_excluded;
    only_excluded.subscribe("a", 0);
    only_excluded.post(task(1, 1.0));
    only_excluded.exclude(1, "a");
    EXPECT_FALSE(only_excluded.open_round(0));
}

TEST(BlackboardTest, HigherPriorityProjectsAreAuctionedFirst) {
    Blackboard board;
    board.subscribe("a", 0);
    AuctionTask cheap_urgent = task(1, 1.0);
    cheap_urgent.priority = 10;
    board.post(task(2, 50.0));
    board.post(cheap_urgent);
    ASSERT_TRUE(board.open_round(0));
    EXPECT_EQ(board.call_for("a")->tasks[0].unit_id, 1);
}

TEST(BlackboardTest, AwardsNotTakenInTimeAreAuctionedAgain) {
    BlackboardOptions o;
    o.award_timeout_ms = 1000;
    Blackboard board(o);
    board.subscribe("a", 0);
    board.post(task(1, 1.0));
    ASSERT_TRUE(board.open_round(0));
    ASSERT_TRUE(board.bid(bids_for(*board.call_for("a"), "a", 1.0)).ok());
    ASSERT_EQ(board.close_round_if_due(0).size(), 1u);
    EXPECT_TRUE(board.expire_awards(1000).empty());
    EXPECT_EQ(board.expire_awards(1001), std::vector<int64_t>{1});
    EXPECT_TRUE(board.awards_of("a").empty());
    EXPECT_EQ(board.open_tasks(), 1u);
}

TEST(BlackboardTest, ProviderThatDoesNotBidTakesWhatIsOpen) {
    Blackboard board;
    board.post(task(1, 1.0));
    board.post(task(2, 3.0));
    board.exclude(2, "q");
    auto t = board.take_open("q", WorkScope{});
    ASSERT_TRUE(t.has_value());
    EXPECT_EQ(t->unit_id, 1);  // 2 is costlier, but q may not take it
    EXPECT_FALSE(board.holds(1));
    EXPECT_FALSE(board.take_open("q", WorkScope{}).has_value());
}

// A group's task is for the agents whose scope has the group: others are neither called for it nor
// awarded it, an agent whose scope was never set takes public tasks only, and an agent whose scope
// loses the group hands its award back.
TEST(BlackboardTest, AGroupsTasksGoOnlyToAgentsOfThatGroup) {
    Blackboard board;
    board.subscribe("member", 0);
    board.subscribe("outsider", 0);
    board.subscribe("unknown", 0);
    board.set_scope("member", WorkScope{false, {"g"}});
    board.set_scope("outsider", WorkScope{true, {"other"}});
    AuctionTask grouped = task(1, 5.0);
    grouped.group_id = "g";
    board.post(grouped);
    board.post(task(2, 1.0));
    ASSERT_TRUE(board.open_round(0));
    auto member = board.call_for("member");
    ASSERT_TRUE(member.has_value());
    ASSERT_EQ(member->tasks.size(), 1u);
    EXPECT_EQ(member->tasks[0].unit_id, 1);
    for (const char* agent : {"outsider", "unknown"}) {
        auto r = board.call_for(agent);
        ASSERT_TRUE(r.has_value()) << agent;
        ASSERT_EQ(r->tasks.size(), 1u) << agent;
        EXPECT_EQ(r->tasks[0].unit_id, 2) << agent;
    }
    // Everyone bids for both; the outsiders' bids for the group's task are far better, and lose.
    for (const char* agent : {"member", "outsider", "unknown"}) {
        double t1 = std::string(agent) == "member" ? 100.0 : 0.001;
        ASSERT_TRUE(board.bid(BidSet{agent, board.round()->id, 0, {Bid{1, t1}, Bid{2, 1.0}}}).ok())
            << agent;
    }
    auto awards = board.close_round_if_due(0);
    ASSERT_EQ(awards.size(), 2u);
    EXPECT_EQ(board.awards_of("member"), std::vector<int64_t>{1});
    // The member's account leaves the group: its award goes back on the board, for no one.
    board.set_scope("member", WorkScope{false, {}});
    EXPECT_TRUE(board.awards_of("member").empty());
    EXPECT_EQ(board.open_tasks(), 1u);
    EXPECT_FALSE(board.open_round(0));
    EXPECT_FALSE(board.take_open("q", WorkScope{}).has_value());
    EXPECT_EQ(board.take_open("q", WorkScope{false, {"g"}})->unit_id, 1);
}

TEST(BlackboardTest, BadBidsAreRefusedWithTheReason) {
    Blackboard board;
    board.subscribe("a", 0);
    board.post(task(1, 1.0));
    ASSERT_TRUE(board.open_round(0));
    int64_t round = board.round()->id;
    Status s = board.bid(BidSet{"a", round, 0, {Bid{99, 1.0}}});
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().message.find("unit 99 is not in round"), std::string::npos);
    s = board.bid(BidSet{"a", round, 0, {Bid{1, -1.0}}});
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().message.find("bids[0].duration_s"), std::string::npos);
    s = board.bid(BidSet{"stranger", round, 0, {}});
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().message.find("has not subscribed"), std::string::npos);
}

TEST(BlackboardTest, WithdrawnTaskLeavesEveryPlace) {
    Blackboard board;
    board.subscribe("a", 0);
    board.post(task(1, 1.0));
    board.post(task(2, 2.0));
    ASSERT_TRUE(board.open_round(0));
    board.withdraw(2);  // e.g. the project was cancelled
    auto r = board.call_for("a");
    ASSERT_TRUE(r.has_value());
    ASSERT_EQ(r->tasks.size(), 1u);
    EXPECT_EQ(r->tasks[0].unit_id, 1);
    EXPECT_FALSE(board.holds(2));
}

TEST(BlackboardTest, PredictedMakespanIsTheLongestProcessingTimeSchedule) {
    // LPT on two equal providers: {5, 2} and {4, 3} -> 7.
    EXPECT_DOUBLE_EQ(predict_makespan({2, 3, 4, 5}, {1.0, 1.0}), 7.0);
    // A provider twice as fast takes more: 8 on the fast one (4 s), 2 + 2 on the slow one (4 s).
    EXPECT_DOUBLE_EQ(predict_makespan({8, 2, 2}, {2.0, 1.0}), 4.0);
    EXPECT_DOUBLE_EQ(predict_makespan({1, 1}, {1.0}, 0.5), 3.0);
    EXPECT_DOUBLE_EQ(predict_makespan({1}, {}), 0.0);
}

}  // namespace
}  // namespace yafrid
