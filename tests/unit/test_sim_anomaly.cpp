// The anomaly task in the closed loop (issue "anomaly detection"): simulated
// patrols with a suitcase left on the way and a person walking across, and
// anomaly-free patrols that must raise no alarm. Alarm events, snapshots,
// transitions and the siren line are checked from the files and the lines.
//
// Release build only, like test_sim_scenarios: a patrol is ~30 s optimised.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "test_data.hpp"
#include "vigil/app/sim_anomaly_score.hpp"
#include "vigil/app/sim_run.hpp"

namespace {

using vigil::app::SimOptions;
using vigil::app::SimSummary;

using vigil::test::kOptimisedBuild;

SimOptions world(const std::string& name, std::uint64_t seed) {
  SimOptions opt;
  opt.world_file = std::filesystem::path(VIGIL_SOURCE_DIR) / "config/worlds" / (name + ".toml");
  opt.seed = seed;
  opt.anomaly_method = "robust";
  return opt;
}

SimSummary run(SimOptions opt, const std::string& label) {
  if (opt.out_dir.empty()) opt.out_dir = vigil::test::scratchDir("sim_anomaly_" + label);
  auto result = vigil::app::runSimulation(opt);
  EXPECT_TRUE(result) << (result ? "" : result.error().message);
  if (!result) return {};
  std::cout << label << ": anomaly " << result->metrics["anomaly"].dump() << "\n  tracking "
            << result->metrics["tracking"].dump() << "\n";
  return *result;
}

TEST(DatasetTruth, BorderAndSpecksAreIgnored) {
  cv::Mat objects(20, 40, CV_8UC1, cv::Scalar(0));
  objects(cv::Rect(5, 5, 8, 8)).setTo(255);    // 64 px: an object
  objects(cv::Rect(30, 10, 3, 3)).setTo(255);  // 9 px: too small to count
  cv::Mat truth;
  vigil::app::datasetTruth(objects, 30, truth);
  EXPECT_EQ(truth.at<std::uint8_t>(8, 8), 255);
  EXPECT_EQ(truth.at<std::uint8_t>(8, 4), 128);  // the band around it
  EXPECT_EQ(truth.at<std::uint8_t>(8, 2), 0);
  EXPECT_EQ(truth.at<std::uint8_t>(11, 31), 128);  // the speck
  EXPECT_EQ(cv::countNonZero(truth == 255), 64);
}

TEST(SimAnomalyScore, ThePersonsTrackIsWhicheverFilterFollowsIt) {
  // The suitcase 45 deg to the left, the person 135 deg; the first filter on
  // the suitcase, the second on the person.
  vigil::drivers::sim::World world;
  world.suitcase.centre = {2.0, 2.0};
  world.person.path = {{-2.0, 2.0}, {-2.0, 2.001}};
  world.person.speed_mps = 0.001;
  const vigil::dsp::PanoramaSpec spec{720, 128, 25.0, -45.0};
  vigil::app::SimAnomalyScorer scorer(world, true, true, spec);
  cv::Mat objects(128, 720, CV_8UC1, cv::Scalar(0));
  objects(cv::Rect(80, 60, 21, 21)).setTo(255);   // the suitcase, columns 80..100
  objects(cv::Rect(262, 40, 17, 51)).setTo(255);  // the person: centroid (270, 65)
  cv::Mat truth;
  vigil::app::datasetTruth(objects, 30, truth);
  const vigil::drivers::sim::Pose2D pose{};
  vigil::app::AnomalyStatus status;
  status.targets = 2;
  scorer.addFrame(1.0, pose, objects, truth, status);  // both visible, nothing confirmed
  status.target_estimates[0].x_px = 90.0f;
  status.target_estimates[0].y_px = 70.0f;
  status.target_estimates[1].x_px = 273.0f;
  status.target_estimates[1].y_px = 69.0f;
  status.target_confirmed = {true, true, false, false};
  status.estimate = status.target_estimates[0];
  status.track_confirmed = true;
  status.target_height_m = {0.6, 1.8, 0.0, 0.0};
  scorer.addFrame(1.5, pose, objects, truth, status);
  ASSERT_TRUE(scorer.meanPersonErrorPx().has_value());
  EXPECT_NEAR(*scorer.meanPersonErrorPx(), 5.0, 1e-6);  // the second filter's (3, 4) off the centroid
  EXPECT_FALSE(scorer.firstFilterPersonErrorPx().has_value());
  ASSERT_TRUE(scorer.lockSeconds("person").has_value());
  EXPECT_NEAR(*scorer.lockSeconds("person"), 0.5, 1e-9);
  EXPECT_FALSE(scorer.firstFilterLockSeconds("person").has_value());
  ASSERT_TRUE(scorer.firstFilterLockSeconds("suitcase").has_value());
  EXPECT_NEAR(*scorer.firstFilterLockSeconds("suitcase"), 0.5, 1e-9);
  // The second filter unconfirmed: the person is not tracked in this frame.
  status.target_confirmed = {true, false, false, false};
  scorer.addFrame(2.0, pose, objects, truth, status);
  EXPECT_NEAR(*scorer.meanPersonErrorPx(), 5.0, 1e-6);
  ASSERT_EQ(scorer.frameRows().size(), 3u);
  EXPECT_EQ(scorer.frameRows()[1].person_track, 1);
  EXPECT_DOUBLE_EQ(scorer.frameRows()[1].estimate_height_m, 0.6);  // the first filter's object's
  EXPECT_EQ(scorer.frameRows()[2].person_track, -1);
  EXPECT_EQ(scorer.personOffBlobFrames(), 0);
  // A filter whose nearest blob is the person's, but 100 px off it, is not
  // on the person.
  status.target_estimates[1].x_px = 370.0f;
  status.target_confirmed = {true, true, false, false};
  scorer.addFrame(2.5, pose, objects, truth, status);
  EXPECT_NEAR(*scorer.meanPersonErrorPx(), 5.0, 1e-6);
  EXPECT_EQ(scorer.personOffBlobFrames(), 1);
}

class SimAnomaly : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!kOptimisedBuild) GTEST_SKIP() << "closed-loop patrols run in the release build (make test-release)";
  }
};

// What the closed loop shows today (docs/anomaly.md "In the closed loop"):
// alarms only on the scenario's objects, each with its event line and
// snapshot, the siren and the ALARM state for each, the track on the object
// while confirmed, the walker and the suitcase alarmed exactly once each (the
// office's suitcase since the robust seeds where the references agree), the
// walker locked within 1 s of entering view in every world (the lab's since
// the upright blobs, docs/anomaly.md "Two objects as one blob").
void expectAlarmsOnlyOnObjects(const SimSummary& s, const std::filesystem::path& out) {
  EXPECT_TRUE(s.completed);
  // The walker is one object however often the filter loses and re-finds it.
  EXPECT_EQ(s.person_alarms, 1);
  EXPECT_EQ(s.false_alarms, 0);
  // The figures, from whichever filter is on the person: the
  // estimate against the walking person's centroid and the lock within 1 s
  // of the person entering view (docs/anomaly.md "The seam, and the person's
  // track in whichever filter", "Two objects as one blob").
  ASSERT_TRUE(s.tracking_error_px.has_value());
  ASSERT_TRUE(s.tracking_error_all_px.has_value());
  ASSERT_TRUE(s.person_lock_s.has_value());
  EXPECT_LE(*s.person_lock_s, 1.0);
  // A guard for the nearest-object figure (the suitcase too), as before.
  EXPECT_LE(*s.tracking_error_all_px, 20.0);
  std::ifstream events(out / "events" / "events.jsonl");
  int lines = 0;
  for (std::string line; std::getline(events, line);) {
    const auto j = nlohmann::json::parse(line);
    if (j["kind"] != "alarm") continue;  // transitions are in the log too
    ++lines;
    EXPECT_EQ(j["method"], "robust");
    EXPECT_TRUE(std::filesystem::exists(out / "events" / j["snapshot"].get<std::string>())) << line;
  }
  EXPECT_EQ(lines, s.alarms);
  // Each alarm enters ALARM unless it is already there (two targets may
  // alarm in one frame: corridor seed 2, the suitcase and the walker at
  // 130.6 s); the simulated operator resets each time: the siren sounds once
  // per entry.
  int alarm_transitions = 0;
  for (const auto& e : s.events) alarm_transitions += e.find("PATROL -> ALARM") != std::string::npos ? 1 : 0;
  EXPECT_GE(alarm_transitions, 1);
  EXPECT_LE(alarm_transitions, s.alarms);
  EXPECT_EQ(s.metrics["anomaly"]["siren_activations"].get<int>(), alarm_transitions);
}

TEST_F(SimAnomaly, OfficeAlarmsOnlyOnTheScenarioObjects) {
  SimOptions opt = world("office", 1);
  opt.suitcase = opt.person = true;
  opt.out_dir = vigil::test::scratchDir("sim_anomaly_office");
  const SimSummary s = run(opt, "office");
  expectAlarmsOnlyOnObjects(s, opt.out_dir);
  EXPECT_EQ(s.suitcase_alarms, 1);
  // Measured 4.1 px (the first filter alone 4.5): the walker stays small
  // (< 2000 px) in the office.
  EXPECT_LE(*s.tracking_error_px, 10.0);
}

TEST_F(SimAnomaly, CorridorAlarmsOnlyOnTheScenarioObjects) {
  SimOptions opt = world("corridor", 2);
  opt.suitcase = opt.person = true;
  opt.out_dir = vigil::test::scratchDir("sim_anomaly_corridor");
  const SimSummary s = run(opt, "corridor");
  expectAlarmsOnlyOnObjects(s, opt.out_dir);
  EXPECT_EQ(s.suitcase_alarms, 1);
  // The 10 px: measured 1.3 px (the first filter alone 1.4) with the
  // estimate at the middle of the near walker's flat top, 6.7 px with the
  // tie broken among the particles, 12.0 px with the first tied one
  // (docs/anomaly.md "The middle of the flat top").
  EXPECT_LE(*s.tracking_error_px, 5.0);
}

TEST_F(SimAnomaly, LabAlarmsOnlyOnTheScenarioObjects) {
  SimOptions opt = world("lab", 1);
  opt.suitcase = opt.person = true;
  opt.out_dir = vigil::test::scratchDir("sim_anomaly_lab");
  const SimSummary s = run(opt, "lab");
  // Measured 0.27 s (1.33 before the upright blobs' 1.5 x / mean 0.75, 2.13 s
  // before the agreed seeds).
  expectAlarmsOnlyOnObjects(s, opt.out_dir);
  // The walker is in view nearly all the pass: the suitcase alarms through
  // the second target's filter (docs/anomaly.md "Two targets").
  EXPECT_EQ(s.suitcase_alarms, 1);
  // Measured 4.4 px, the 10 (docs/anomaly.md "The middle of the flat top").
  EXPECT_LE(*s.tracking_error_px, 10.0);
}

TEST_F(SimAnomaly, DemoAlarmsOnceOnEachObject) {
  // vigil demo's patrol (the office, seed 1, put down 25 cm off the route and
  // turned 8 deg): the walker stands turning at its path's end 25 s after it
  // was last seen walking, its foot still; judged by its foot alone that was
  // a new object and the person alarmed twice. Its height tells (app/alarm.hpp).
  SimOptions opt = world("office", 1);
  opt.suitcase = opt.person = true;
  opt.lateral_offset_m = 0.25;
  opt.heading_offset_deg = 8.0;
  opt.out_dir = vigil::test::scratchDir("sim_anomaly_demo");
  const SimSummary s = run(opt, "demo");
  EXPECT_TRUE(s.completed);
  EXPECT_EQ(s.person_alarms, 1);
  EXPECT_EQ(s.suitcase_alarms, 1);
  EXPECT_EQ(s.false_alarms, 0);
}

void expectNoAlarms(const char* name, std::uint64_t seed) {
  SimOptions opt = world(name, seed);
  opt.score_every = 1000;  // nothing to score; saves the truth renders
  const SimSummary s = run(opt, std::string("clean_") + name + "_" + std::to_string(seed));
  EXPECT_TRUE(s.completed) << name << " seed " << seed;
  EXPECT_EQ(s.alarms, 0) << name << " seed " << seed;
}

// Seeds 1-10 without anomalies, the worlds in turn: no alarm at all. Before
// the world placement and the candidate time (app/alarm.hpp) the lab's
// seeds 6 and 9 and the office's 2 and 5 each raised one or two, on the
// floor near the robot at the patrol's start or on parallax of the carpet.
TEST_F(SimAnomaly, NoAlarmsWithoutAnomalies) {
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    const char* worlds[] = {"lab", "corridor", "office"};
    expectNoAlarms(worlds[seed % 3], seed);
  }
}

}  // namespace
