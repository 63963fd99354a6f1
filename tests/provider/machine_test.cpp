// The provider's state machine against a fake server: lost connections, 5xx, a lease lost while
// rendering, a cancelled project, a server that forgot us. Naps are recorded, never slept.
#include "provider/machine.h"

#include <gtest/gtest.h>

#include "fakes.h"

namespace yafrid {
namespace {

class MachineTest : public ::testing::Test {
  protected:
    std::unique_ptr<ProviderMachine> machine(int max_units = 0,
                                             std::function<bool()> may_work = {}) {
        MachineOptions o;
        o.max_units = max_units;
        o.may_work = std::move(may_work);
        o.heartbeat_ms = 1;
        auto m = std::make_unique<ProviderMachine>(
            server_, renderer_, o, stop_,
            [this](int ms, bool wake_on_stop) {
                naps_.push_back(ms);
                if (!wake_on_stop) sleeps_through_stop_.push_back(ms);
            },
            [] { return int64_t(0); });
        return m;
    }
    // Steps until the machine is in `state` (at most `limit` steps).
    static bool run_until(ProviderMachine& m, ProviderState state, int limit = 100) {
        for (int i = 0; i < limit; ++i)
            if (m.step() == state) return true;
        return false;
    }

    FakeServer server_;
    FakeRenderer renderer_;
    std::atomic<bool> stop_{false};
    std::vector<int> naps_;
    std::vector<int> sleeps_through_stop_;  // back-offs a stop does not cut short
};

TEST_F(MachineTest, RegistersRendersUploadsAndLeavesAfterItsUnits) {
    server_.units = {unit(7)};
    server_.work_answers = {PortReply{200, ""}};
    auto m = machine(1);
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(server_.registrations, 1);
    ASSERT_EQ(server_.uploads.size(), 1u);
    EXPECT_EQ(server_.uploads[0].first, 7);
    Image seven(2, 2);
    for (Rgb& c : seven.pixels()) c = Rgb(7.0f);
    EXPECT_EQ(server_.uploads[0].second, encode_tile(seven));
    EXPECT_EQ(server_.leaves, 1);
    EXPECT_EQ(m->units_done(), 1);
    std::vector<ProviderState> expected = {ProviderState::kIdle,      ProviderState::kRendering,
                                           ProviderState::kUploading, ProviderState::kIdle,
                                           ProviderState::kLeaving,   ProviderState::kStopped};
    EXPECT_EQ(m->history(), expected);
}

TEST_F(MachineTest, LostConnectionMidUploadKeepsTheTileAndRetriesWithBackoff) {
    server_.units = {unit(3)};
    server_.work_answers = {PortReply{200, ""}};
    server_.upload_answers = {Error(ErrorCode::kIo, "connection reset"),
                              Error(ErrorCode::kIo, "connection refused"),
                              Error(ErrorCode::kIo, "timeout"), PortReply{200, ""}};
    auto m = machine(1);
    EXPECT_EQ(m->run(), 0);
    ASSERT_EQ(server_.uploads.size(), 4u);
    for (const auto& up : server_.uploads) EXPECT_EQ(up.second, server_.uploads[0].second);
    EXPECT_EQ(naps_, (std::vector<int>{250, 500, 1000}));  // doubling back-off
    EXPECT_EQ(sleeps_through_stop_, naps_);  // a finished tile's retries wait even after a stop
    EXPECT_EQ(m->units_done(), 1);
    EXPECT_EQ(renderer_.renders, 1);  // never rendered again
}

TEST_F(MachineTest, ServerErrorsAreRetriedAndTheBackoffResetsAfterASuccess) {
    server_.units = {unit(1), unit(2)};
    server_.work_answers = {PortReply{200, ""}, Error(ErrorCode::kIo, "refused"),
                            PortReply{200, ""}};
    server_.upload_answers = {PortReply{503, "busy"}, PortReply{200, ""},
                              PortReply{500, "disk full"}, PortReply{200, ""}};
    auto m = machine(2);
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(m->units_done(), 2);
    EXPECT_EQ(server_.uploads.size(), 4u);
    EXPECT_EQ(naps_, (std::vector<int>{250, 250, 250}));
}

TEST_F(MachineTest, ALeaseLostWhileRenderingStopsTheRenderAndUploadsNothing) {
    server_.units = {unit(5)};
    server_.work_answers = {PortReply{200, ""}};
    server_.lease_valid = false;  // the unit went to someone else meanwhile
    renderer_.mode = FakeRenderer::kUntilCancelled;
    auto m = machine(1);
    EXPECT_EQ(m->run(), 0);
    EXPECT_GE(server_.heartbeats, 1);
    EXPECT_TRUE(server_.uploads.empty());
    EXPECT_TRUE(server_.failures.empty());  // not a failure of ours: nothing to report
    EXPECT_EQ(m->units_done(), 0);
}

TEST_F(MachineTest, HeartbeatsWhileRenderingKeepTheUnit) {
    server_.units = {unit(5)};
    server_.work_answers = {PortReply{200, ""}};
    // A long render: it ends after the server has seen three heartbeats, each answered valid.
    renderer_.until = [this] {
        std::lock_guard<std::mutex> lock(server_.mu);
        return server_.heartbeats >= 3;
    };
    auto m = machine(1);
    ASSERT_TRUE(run_until(*m, ProviderState::kRendering));
    m->step();
    EXPECT_EQ(m->state(), ProviderState::kUploading);
    EXPECT_GE(server_.heartbeats, 3);
    m->run();
    EXPECT_EQ(m->units_done(), 1);
}

TEST_F(MachineTest, ACancelledProjectsTileIsDroppedNotRetried) {
    server_.units = {unit(4), unit(6)};
    server_.work_answers = {PortReply{200, ""}, PortReply{200, ""}};
    server_.upload_answers = {PortReply{409, "project p-1 is cancelled"}, PortReply{200, ""}};
    auto m = machine(2);
    EXPECT_EQ(m->run(), 0);
    ASSERT_EQ(server_.uploads.size(), 2u);
    EXPECT_EQ(server_.uploads[0].first, 4);
    EXPECT_EQ(server_.uploads[1].first, 6);  // went on with the next unit
    EXPECT_TRUE(naps_.empty());
    EXPECT_EQ(m->units_done(), 1);
}

TEST_F(MachineTest, AServerRestartedWithANewDatabaseIsJoinedAgain) {
    server_.units = {unit(9)};
    server_.work_answers = {PortReply{404, "unknown provider 'prov-1': register again"},
                            PortReply{200, ""}};
    auto m = machine(1);
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(server_.registrations, 2);
    EXPECT_EQ(m->units_done(), 1);
}

TEST_F(MachineTest, AServerAwayIsAskedAgainWithBackoffUpToItsBound) {
    for (int i = 0; i < 8; ++i) server_.work_answers.push_back(Error(ErrorCode::kIo, "refused"));
    server_.work_answers.push_back(PortReply{200, ""});
    server_.units = {unit(2)};
    auto m = machine(1);
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(naps_, (std::vector<int>{250, 500, 1000, 2000, 4000, 5000, 5000, 5000}));
    EXPECT_EQ(m->units_done(), 1);
}

TEST_F(MachineTest, ARenderFailureIsReportedWithItsMessageAndTheLease) {
    server_.units = {unit(8)};
    server_.work_answers = {PortReply{200, ""}};
    server_.failure_answers = {Error(ErrorCode::kIo, "refused"), PortReply{200, ""}};
    renderer_.mode = FakeRenderer::kFail;
    auto m = machine(1);
    EXPECT_EQ(m->run(), 0);
    ASSERT_EQ(server_.failures.size(), 2u);  // retried once the server was back
    EXPECT_EQ(server_.failures[0].first, 8);
    EXPECT_EQ(server_.failures[0].second, "scene.gltf: line 3: broken");
    EXPECT_TRUE(server_.uploads.empty());
}

TEST_F(MachineTest, EmptyAnswersThatComeAtOnceMakeItNap) {
    server_.work_answers = {PortReply{204, ""}, PortReply{204, ""}};
    auto m = machine();
    ASSERT_TRUE(run_until(*m, ProviderState::kIdle));  // registered
    m->step();
    m->step();
    EXPECT_EQ(naps_, (std::vector<int>{500, 500}));  // no spinning against --poll-seconds 0
}

TEST_F(MachineTest, OutsideItsWorkingHoursItAsksForNoWorkUntilTheyBegin) {
    server_.units = {unit(3)};
    server_.work_answers = {PortReply{200, ""}};
    bool open = false;
    auto m = machine(1, [&] { return open; });
    ASSERT_TRUE(run_until(*m, ProviderState::kIdle));  // registered, then waits
    naps_.clear();
    for (int i = 0; i < 5; ++i) EXPECT_EQ(m->step(), ProviderState::kIdle);
    EXPECT_EQ(server_.work_answers.size(), 1u);  // never asked
    EXPECT_EQ(naps_, std::vector<int>(5, 1000));
    open = true;  // the window opens: it takes the unit
    EXPECT_EQ(m->step(), ProviderState::kRendering);
    EXPECT_TRUE(server_.work_answers.empty());
    // A stop while it waits for its hours leaves at once.
    open = false;
    EXPECT_TRUE(run_until(*m, ProviderState::kStopped));
    EXPECT_EQ(server_.uploads.size(), 1u);
}

// A pause aborts the long poll for work (HttpGridPort's pause flag): the failed request is the
// pause's doing, not the server's, so the machine waits at its gate without a back-off.
TEST_F(MachineTest, ALongPollAbortedByAPauseIsNoServerFailure) {
    bool open = true;
    auto m = machine(0, [&] { return open; });
    ASSERT_TRUE(run_until(*m, ProviderState::kIdle));
    server_.work_answers = {Error(ErrorCode::kIo, "aborted by a callback")};
    server_.before_work = [&] { open = false; };  // paused while the poll waits
    naps_.clear();
    EXPECT_EQ(m->step(), ProviderState::kIdle);
    EXPECT_TRUE(naps_.empty());  // no back-off
    server_.before_work = {};
    EXPECT_EQ(m->step(), ProviderState::kIdle);
    EXPECT_EQ(naps_, std::vector<int>{1000});  // the gate's wait
    // The same failure with the gate open is the server's: a back-off.
    open = true;
    server_.work_answers = {Error(ErrorCode::kIo, "refused")};
    EXPECT_EQ(m->step(), ProviderState::kBackingOff);
}

// Every change of state is told (the provider's page shows it), after the change.
TEST_F(MachineTest, TellsEveryChangeOfState) {
    server_.units = {unit(5)};
    server_.work_answers = {PortReply{200, ""}};
    auto m = machine(1);
    std::vector<ProviderState> told;
    std::vector<int> done;
    m->on_state = [&](ProviderState s) {
        told.push_back(s);
        done.push_back(m->units_done());
        EXPECT_EQ(m->state(), s);
    };
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(told, m->history());
    ASSERT_EQ(done.size(), 6u);
    EXPECT_EQ(done[2], 0);  // uploading
    EXPECT_EQ(done[3], 1);  // idle again, the unit accepted
}

TEST_F(MachineTest, AStopFinishesTheUnitInHandThenLeaves) {
    server_.units = {unit(1), unit(2)};
    server_.work_answers = {PortReply{200, ""}, PortReply{200, ""}};
    auto m = machine();
    ASSERT_TRUE(run_until(*m, ProviderState::kRendering));
    stop_ = true;
    EXPECT_EQ(m->run(), 0);
    ASSERT_EQ(server_.uploads.size(), 1u);  // the unit in hand, not the next one
    EXPECT_EQ(server_.leaves, 1);
}

TEST_F(MachineTest, AFinishedTileIsStillUploadedWhenTheServerIsBackAfterAStop) {
    server_.units = {unit(3)};
    server_.work_answers = {PortReply{200, ""}};
    server_.upload_answers = {Error(ErrorCode::kIo, "refused"), Error(ErrorCode::kIo, "refused"),
                              PortReply{200, ""}};
    auto m = machine();
    ASSERT_TRUE(run_until(*m, ProviderState::kRendering));
    stop_ = true;  // asked to stop while the tile renders
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(m->units_done(), 1);
    EXPECT_EQ(sleeps_through_stop_, (std::vector<int>{250, 500}));  // real waits, not cut short
    EXPECT_EQ(server_.leaves, 1);
}

TEST_F(MachineTest, AnUploadsAnswerThatLeasesTheNextUnitIsRenderedWithoutAskingForWork) {
    server_.next_with_uploads = true;
    server_.units = {unit(1), unit(2), unit(3)};
    server_.work_answers = {PortReply{200, ""}};  // asked for work once: the rest come with uploads
    auto m = machine(3);
    EXPECT_EQ(m->run(), 0);
    ASSERT_EQ(server_.uploads.size(), 3u);
    EXPECT_EQ(server_.uploads[1].first, 2);
    EXPECT_EQ(server_.uploads[2].first, 3);
    // The last upload does not ask: --max-units 3 is reached, and a unit leased then would sit
    // on the server until the leave hands it back.
    EXPECT_EQ(server_.uploads_wanting_next, (std::vector<bool>{true, true, false}));
    EXPECT_TRUE(server_.work_answers.empty());
    EXPECT_EQ(m->units_done(), 3);
    std::vector<ProviderState> expected = {ProviderState::kIdle,      ProviderState::kRendering,
                                           ProviderState::kUploading, ProviderState::kRendering,
                                           ProviderState::kUploading, ProviderState::kRendering,
                                           ProviderState::kUploading, ProviderState::kIdle,
                                           ProviderState::kLeaving,   ProviderState::kStopped};
    EXPECT_EQ(m->history(), expected);
}

TEST_F(MachineTest, AnUploadWithoutANextUnitGoesBackToAskingForWork) {
    // An older server ignores the question; a newer one may have nothing now.
    server_.units = {unit(1), unit(2)};
    server_.work_answers = {PortReply{200, ""}, PortReply{200, ""}};
    auto m = machine(2);
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(server_.uploads.size(), 2u);
    EXPECT_EQ(server_.uploads_wanting_next, (std::vector<bool>{true, false}));
    EXPECT_TRUE(server_.work_answers.empty());  // both came from asking
}

TEST_F(MachineTest, ARefusedUploadLeasesNothingAndAPausedMachineDoesNotAsk) {
    server_.next_with_uploads = true;
    server_.units = {unit(1), unit(2), unit(3)};
    server_.work_answers = {PortReply{200, ""}, PortReply{200, ""}};
    server_.upload_answers = {PortReply{409, "cancelled"}};
    bool may = true;
    auto m = machine(0, [&] { return may; });
    ASSERT_TRUE(run_until(*m, ProviderState::kUploading));
    EXPECT_EQ(m->step(), ProviderState::kIdle);  // refused: no next unit from that answer
    EXPECT_EQ(server_.units.size(), 2u);
    ASSERT_TRUE(run_until(*m, ProviderState::kUploading));
    may = false;  // paused while rendering unit 2
    EXPECT_EQ(m->step(), ProviderState::kIdle);
    EXPECT_EQ(server_.uploads_wanting_next, (std::vector<bool>{true, false}));
    EXPECT_EQ(server_.units.size(), 1u);  // unit 3 stays on the server
}

TEST_F(MachineTest, AStopDuringAnUploadThatLeasedTheNextUnitLeavesWithoutRenderingIt) {
    server_.next_with_uploads = true;
    server_.units = {unit(1), unit(2)};
    server_.work_answers = {PortReply{200, ""}};
    auto m = machine();
    ASSERT_TRUE(run_until(*m, ProviderState::kUploading));
    server_.before_upload = [&] { stop_ = true; };
    EXPECT_EQ(m->step(), ProviderState::kLeaving);
    EXPECT_EQ(m->run(), 0);
    EXPECT_EQ(server_.uploads.size(), 1u);
    EXPECT_EQ(server_.leaves, 1);  // the leave hands unit 2 back
    EXPECT_EQ(m->units_done(), 1);
}

}  // namespace
}  // namespace yafrid
