// The provider's bidding region against a fake server: it waits for its registration, bids each
// task its expected seconds, says how soon it could start, learns from its tasks' real times, and
// backs off when the server is away. Naps are recorded, never slept.
#include "provider/bidder.h"

#include <gtest/gtest.h>

#include "fakes.h"

namespace yafrid {
namespace {

OfferedTask task(int64_t id, double work) {
    OfferedTask t;
    t.unit_id = id;
    t.project_id = "p";
    t.work = work;
    return t;
}

CallForProposals call(int64_t round, std::vector<OfferedTask> tasks,
                      std::vector<int64_t> awards = {}) {
    CallForProposals c;
    c.round = round;
    c.tasks = std::move(tasks);
    c.awards = std::move(awards);
    return c;
}

class BidderTest : public ::testing::Test {
  protected:
    std::unique_ptr<Bidder> bidder(double speed = 1.0, Bidder::WorkOf work_of = {},
                                   std::function<bool()> may_work = {}) {
        BidderOptions o;
        o.speed = speed;
        o.may_work = std::move(may_work);
        return std::make_unique<Bidder>(
            server_, o, stop_, [this](int ms) { naps_.push_back(ms); }, [this] { return now_; },
            std::move(work_of));
    }
    // Queues a call the server hands out at the next request.
    void offer(CallForProposals c) {
        server_.call_answers.push_back(PortReply{200, ""});
        server_.calls.push_back(std::move(c));
    }
    // Registers the bidder and steps it through one call: listening, then bidding.
    static void answer_one(Bidder& b) {
        b.registered();
        if (b.state() == BidderState::kWaiting) {
            ASSERT_EQ(b.step(), BidderState::kListening);
        }
        ASSERT_EQ(b.step(), BidderState::kBidding);
        ASSERT_EQ(b.step(), BidderState::kListening);
    }

    FakeServer server_;
    std::atomic<bool> stop_{false};
    std::vector<int> naps_;
    int64_t now_ = 1000;
};

TEST_F(BidderTest, WaitsForTheRegistrationBeforeAskingForCalls) {
    auto b = bidder();
    EXPECT_EQ(b->step(), BidderState::kWaiting);
    EXPECT_EQ(b->step(), BidderState::kWaiting);
    EXPECT_EQ(server_.call_requests, 0);
    EXPECT_EQ(naps_, (std::vector<int>{100, 100}));
    b->registered();
    EXPECT_EQ(b->step(), BidderState::kListening);
    EXPECT_EQ(b->step(), BidderState::kListening);  // 204: no call yet
    EXPECT_EQ(server_.call_requests, 1);
}

TEST_F(BidderTest, OutsideItsMachinesWorkingHoursItAsksForNoCalls) {
    bool open = false;
    auto b = bidder(1.0, {}, [&] { return open; });
    b->registered();
    EXPECT_EQ(b->step(), BidderState::kListening);
    naps_.clear();
    for (int i = 0; i < 3; ++i) EXPECT_EQ(b->step(), BidderState::kListening);
    EXPECT_EQ(server_.call_requests, 0);
    EXPECT_EQ(naps_, std::vector<int>(3, 1000));
    open = true;
    offer(call(3, {task(1, 1.0)}));
    EXPECT_EQ(b->step(), BidderState::kBidding);
    EXPECT_EQ(server_.call_requests, 1);
}

// The queue is what the server says the agent has won, less the unit in hand, each with the
// time the agent expects it to take.
TEST_F(BidderTest, ItsQueueIsTheTasksItWonAndHasNotStarted) {
    auto b = bidder(2.0);
    offer(call(1, {task(1, 4.0), task(2, 10.0), task(3, 6.0)}));
    answer_one(*b);
    EXPECT_TRUE(b->queue().empty());  // bids, no awards yet
    CallForProposals next = call(2, {});
    next.awards = {1, 2};
    offer(next);
    answer_one(*b);
    auto q = b->queue();
    ASSERT_EQ(q.size(), 2u);
    EXPECT_EQ(q[0].unit_id, 1);
    EXPECT_DOUBLE_EQ(q[0].seconds, 2.0);
    WorkAssignment w;
    w.unit_id = 1;
    b->started(w);
    ASSERT_EQ(b->queue().size(), 1u);
    EXPECT_EQ(b->queue()[0].unit_id, 2);
    b->rendered(w, true, 2.0);
    ASSERT_EQ(b->queue().size(), 1u);
}

// A pause (or the end of the hours) while a call is on its way: the call is dropped unanswered,
// so the agent wins nothing its machine would not take.
TEST_F(BidderTest, ACallThatArrivesAfterThePauseIsNotAnswered) {
    bool open = true;
    auto b = bidder(1.0, {}, [&] { return open; });
    b->registered();
    EXPECT_EQ(b->step(), BidderState::kListening);
    offer(call(4, {task(1, 1.0)}));
    EXPECT_EQ(b->step(), BidderState::kBidding);  // the call came
    open = false;                                 // paused before the bids went out
    EXPECT_EQ(b->step(), BidderState::kListening);
    EXPECT_TRUE(server_.bids.empty());
}

TEST_F(BidderTest, BidsEachTaskItsWorkOverItsSpeedInTheCallsRound) {
    auto b = bidder(2.0);
    offer(call(7, {task(1, 4.0), task(2, 10.0)}));
    answer_one(*b);
    ASSERT_EQ(server_.bids.size(), 1u);
    const BidSet& s = server_.bids[0];
    EXPECT_EQ(s.round, 7);
    EXPECT_DOUBLE_EQ(s.ready_s, 0.0);  // idle: it can start at once
    ASSERT_EQ(s.bids.size(), 2u);
    EXPECT_EQ(s.bids[0].unit_id, 1);
    EXPECT_DOUBLE_EQ(s.bids[0].duration_s, 2.0);
    EXPECT_EQ(s.bids[1].unit_id, 2);
    EXPECT_DOUBLE_EQ(s.bids[1].duration_s, 5.0);
}

TEST_F(BidderTest, BidsAtTheWorkItsOwnRulesWouldRender) {
    // The agent's rules would render every task at three times the planned cost.
    auto b = bidder(1.0, [](const OfferedTask& t) { return t.work * 3; });
    offer(call(1, {task(1, 2.0)}));
    answer_one(*b);
    ASSERT_EQ(server_.bids.size(), 1u);
    EXPECT_DOUBLE_EQ(server_.bids[0].bids[0].duration_s, 6.0);
}

TEST_F(BidderTest, ItsBacklogIsTheRestOfTheUnitInHandPlusTheAwardsNotStarted) {
    auto b = bidder(1.0);
    offer(call(1, {task(1, 4.0), task(2, 6.0), task(3, 100.0)}));
    answer_one(*b);
    // It won 1 and 2 (not 3) and started 1 a second ago.
    b->started(unit(1));
    now_ += 1000;
    offer(call(2, {task(4, 1.0)}, {1, 2}));
    answer_one(*b);
    ASSERT_EQ(server_.bids.size(), 2u);
    EXPECT_DOUBLE_EQ(server_.bids[1].ready_s, (4.0 - 1.0) + 6.0);
    // Unit 1 is done; 2 was taken by another agent after all (it is no longer among our awards):
    // neither counts any more, nor does task 3, which we never won.
    b->rendered(unit(1), true, 1.0 * 4.0);
    offer(call(3, {task(5, 1.0)}, {}));
    answer_one(*b);
    EXPECT_DOUBLE_EQ(server_.bids[2].ready_s, 0.0);
}

TEST_F(BidderTest, AQueueUnitWithoutAnEstimateIsGuessedHalfDone) {
    auto b = bidder(1.0);
    b->registered();
    b->started(unit(9));  // handed out from the queue: we never bid for it
    now_ += 3000;
    offer(call(1, {task(1, 1.0)}));
    answer_one(*b);
    EXPECT_DOUBLE_EQ(server_.bids[0].ready_s, 3.0);
}

TEST_F(BidderTest, TheTimeItsTasksReallyTookCalibratesItsNextBids) {
    auto b = bidder(1.0);
    offer(call(1, {task(1, 4.0)}));
    answer_one(*b);
    b->started(unit(1));
    b->rendered(unit(1), true, 10.0);  // 2.5 times as long as its bid: a third of the way there
    EXPECT_DOUBLE_EQ(b->calibration(), 1.5);
    offer(call(2, {task(2, 4.0)}));
    answer_one(*b);
    EXPECT_DOUBLE_EQ(server_.bids[1].bids[0].duration_s, 6.0);

    // A failed render and an analysis unit teach it nothing.
    b->started(unit(2));
    b->rendered(unit(2), false, 100.0);
    WorkAssignment analysis = unit(3);
    analysis.kind = WorkKind::kAnalysis;
    b->started(analysis);
    b->rendered(analysis, true, 100.0);
    EXPECT_DOUBLE_EQ(b->calibration(), 1.5);
}

TEST_F(BidderTest, AServerAwayIsAskedAgainWithBackoffUpToItsBound) {
    auto b = bidder();
    b->registered();
    ASSERT_EQ(b->step(), BidderState::kListening);
    for (int i = 0; i < 7; ++i)
        server_.call_answers.push_back(make_error(ErrorCode::kIo, "connection refused"));
    for (int i = 0; i < 7; ++i) {
        ASSERT_EQ(b->step(), BidderState::kBackingOff);
        ASSERT_EQ(b->step(), BidderState::kListening);
    }
    EXPECT_EQ(naps_, (std::vector<int>{250, 500, 1000, 2000, 4000, 5000, 5000}));
    // Back again: an answer resets the back-off.
    b->step();  // 204
    server_.call_answers.push_back(PortReply{503, "busy"});
    ASSERT_EQ(b->step(), BidderState::kBackingOff);
    b->step();
    EXPECT_EQ(naps_.back(), 250);
}

TEST_F(BidderTest, AServerThatForgotUsIsAskedAgainAfterABackoff) {
    auto b = bidder();
    b->registered();
    b->step();
    server_.call_answers.push_back(PortReply{403, "unknown provider"});
    EXPECT_EQ(b->step(), BidderState::kBackingOff);
    EXPECT_EQ(b->step(), BidderState::kListening);
    EXPECT_EQ(naps_, std::vector<int>{250});
}

TEST_F(BidderTest, BidsForAClosedRoundOrLostInTransitAreNotSentAgain) {
    auto b = bidder();
    offer(call(1, {task(1, 1.0)}));
    server_.bid_answers.push_back(PortReply{409, "round 1 has closed"});
    answer_one(*b);
    EXPECT_EQ(server_.bids.size(), 1u);
    EXPECT_EQ(b->step(), BidderState::kListening);  // 204: nothing is re-sent
    offer(call(2, {task(2, 1.0)}));
    server_.bid_answers.push_back(make_error(ErrorCode::kIo, "connection reset"));
    ASSERT_EQ(b->step(), BidderState::kBidding);
    EXPECT_EQ(b->step(), BidderState::kBackingOff);
    EXPECT_EQ(b->step(), BidderState::kListening);
    EXPECT_EQ(b->step(), BidderState::kListening);
    EXPECT_EQ(server_.bids.size(), 2u);
}

TEST_F(BidderTest, EmptyAnswersThatComeAtOnceMakeItNap) {
    auto b = bidder();
    b->registered();
    b->step();
    EXPECT_EQ(b->step(), BidderState::kListening);  // the fake clock stands still: "at once"
    EXPECT_EQ(naps_, std::vector<int>{500});
}

TEST_F(BidderTest, AStopOrTheEndOfTheWorkCycleStopsIt) {
    auto b = bidder();
    b->registered();
    b->step();
    offer(call(1, {task(1, 1.0)}));
    stop_ = true;  // a call that arrives after the stop is not answered
    EXPECT_EQ(b->step(), BidderState::kStopped);
    EXPECT_TRUE(server_.bids.empty());

    stop_ = false;
    auto c = bidder();
    c->finish();
    EXPECT_EQ(c->step(), BidderState::kStopped);
}

TEST(ProviderMachineBidder, TheMachineRunsItsBidderBesideTheWorkCycle) {
    FakeServer server;
    FakeRenderer renderer;
    std::atomic<bool> stop{false};
    // One call for proposals; the agent wins the task it bid for and is then handed it.
    CallForProposals c = call(1, {task(5, 3.0)});
    server.call_answers.push_back(PortReply{200, ""});
    server.calls.push_back(c);
    // The work cycle's first request is answered after the bid, as the award comes after it.
    int bids_seen = 0;
    server.before_work = [&] {
        for (int i = 0; i < 100000 && bids_seen == 0; ++i) {
            std::this_thread::sleep_for(std::chrono::microseconds(100));
            std::lock_guard<std::mutex> lock(server.mu);
            bids_seen = int(server.bids.size());
        }
    };
    server.work_answers.push_back(PortReply{200, ""});
    server.units.push_back(unit(5));
    MachineOptions mo;
    mo.max_units = 1;
    mo.heartbeat_ms = 1;
    ProviderMachine machine(
        server, renderer, mo, stop, [](int, bool) {}, [] { return int64_t(0); });
    BidderOptions bo;
    bo.speed = 1.0;
    Bidder bidder(
        server, bo, stop, [](int) { std::this_thread::yield(); }, [] { return int64_t(0); });
    machine.attach(&bidder);
    EXPECT_EQ(machine.run(), 0);
    EXPECT_EQ(bidder.state(), BidderState::kStopped);  // ended with the work cycle
    ASSERT_EQ(bids_seen, 1);
    EXPECT_EQ(server.bids[0].bids[0].unit_id, 5);
    EXPECT_DOUBLE_EQ(server.bids[0].bids[0].duration_s, 3.0);
    // The unit it rendered (1.5 s against the 3 s it bid) calibrated it.
    EXPECT_DOUBLE_EQ(bidder.calibration(), 1.0 + (0.5 - 1.0) / 3.0);
    ASSERT_EQ(server.uploads.size(), 1u);
}

}  // namespace
}  // namespace yafrid
