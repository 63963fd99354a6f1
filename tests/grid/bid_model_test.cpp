// The agents' bid arithmetic: work over speed, calibrated by the tasks already done.
#include "grid/bid_model.h"

#include <gtest/gtest.h>

namespace yafrid {
namespace {

TEST(BidModelTest, ExpectedSecondsAreWorkOverSpeed) {
    BidModel m(2.0);
    EXPECT_DOUBLE_EQ(m.seconds(3.0), 1.5);
    EXPECT_DOUBLE_EQ(BidModel(0.0).seconds(3.0), 3.0);  // no benchmark: estimates still order
}

TEST(BidModelTest, TasksThatTakeLongerRaiseTheNextBids) {
    BidModel m(1.0);
    for (int i = 0; i < 20; ++i) m.observe(1.0, 1.5);  // always 50 % over the estimate
    EXPECT_NEAR(m.calibration(), 1.5, 1e-3);
    EXPECT_NEAR(m.seconds(2.0), 3.0, 1e-2);
    m.observe(1.0, 0.75);  // one quicker task moves it a third of the way
    EXPECT_NEAR(m.calibration(), 1.25, 1e-3);
}

TEST(BidModelTest, OddTasksAreBoundedAndEmptyOnesIgnored) {
    BidModel m(1.0);
    m.observe(1.0, 1000.0);  // counted as 4x at most
    EXPECT_NEAR(m.calibration(), 2.0, 1e-9);
    m.observe(0.0, 5.0);
    m.observe(1.0, 0.0);
    EXPECT_NEAR(m.calibration(), 2.0, 1e-9);
}

}  // namespace
}  // namespace yafrid
