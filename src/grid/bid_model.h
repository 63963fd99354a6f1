// An agent's bid arithmetic in MAgArRO's auctions, shared by the provider agent and `yafrid
// simulate`: the expected seconds of a task are its estimated work over the agent's measured
// speed, calibrated by how long the agent's past tasks took against their estimates (as the
// prototype adjusted each agent's speed coefficient after every job).
#pragma once

namespace yafrid {

class BidModel {
  public:
    // speed: benchmark Mpaths/s (<= 0: 1, so that estimates still order the tasks).
    explicit BidModel(double speed = 1.0) : speed_(speed > 0 ? speed : 1.0) {}

    void set_speed(double speed) { speed_ = speed > 0 ? speed : 1.0; }
    double speed() const { return speed_; }
    // How much longer than estimated tasks have taken (1: as estimated).
    double calibration() const { return calibration_; }

    // Expected seconds for a task of `work` estimated benchmark Mpaths.
    double seconds(double work) const { return work / speed_ * calibration_; }

    // A finished task: its estimated work and the seconds it took. Moves the calibration a third
    // of the way to what this task showed, within [1/4, 4] so one odd task cannot spoil the bids.
    void observe(double work, double seconds) {
        if (!(work > 0) || !(seconds > 0)) return;
        double ratio = seconds / (work / speed_);
        ratio = ratio < 0.25 ? 0.25 : (ratio > 4.0 ? 4.0 : ratio);
        calibration_ += (ratio - calibration_) / 3.0;
    }

  private:
    double speed_;
    double calibration_ = 1.0;
};

}  // namespace yafrid
