#pragma once

#include "common/motion/motion.h"

// A procedural walking humanoid for tests (until/besides the synthetic data generator): a
// 21-joint rig with named feet, walking along a curve with bounce, lean, leg and arm swing.
namespace sb::test {

struct WalkOptions {
    int frames = 150;
    double fps = 30;
    double speed = 1.2;           // m/s along the path
    double turn_rate = 0.4;       // rad/s of heading change
    double cadence = 1.8;         // steps per second
    double start_heading = 0.3;   // radians about +Y
    double unit = 0.01;           // file unit of the skeleton (centimetres)
    bool reference_root = false;  // add a static "Reference" root above Hips
};

motion::Skeleton humanoid_skeleton(double unit = 0.01);
motion::Motion procedural_walk(const WalkOptions& options = {});

}  // namespace sb::test
