#pragma once
// Renders what the robot's camera sees in a World (drivers/sim).
//
// The world is 2.5-D: vertical primitives, a floor and a ceiling. Per frame
// each azimuth bin intersects its horizontal ray with the primitives once
// (angularly culled); every pixel then resolves its elevation against that
// short, depth-sorted list. Per-pixel directions are precomputed per target
// (raw camera, panorama spec, equirect size).
#include <cstdint>
#include <memory>

#include <opencv2/core.hpp>

#include "vigil/drivers/sim/pose.hpp"
#include "vigil/drivers/sim/world.hpp"
#include "vigil/dsp/camera_model.hpp"
#include "vigil/dsp/panorama.hpp"

namespace vigil::drivers::sim {

// Applied to the raw image only, in this order: auto gain and vignetting,
// blur, sensor noise, JPEG round trip.
struct CameraEffects {
  bool auto_gain = true;
  double agc_target_mean = 110.0;  // grey level the gain steers the ring's mean to
  double agc_rate = 0.3;           // fraction of the (log) correction applied per frame
  double vignetting = 0.2;         // relative darkening at the image corners (cos^4-like falloff)
  double blur_sigma_px = 0.6;      // Gaussian; 0 = off
  double noise_sigma = 2.0;        // grey levels, per channel; 0 = off
  int jpeg_quality = 0;            // 1..100 = encode and decode through JPEG; 0 = off

  static CameraEffects none() { return {false, 110.0, 0.3, 0.0, 0.0, 0.0, 0}; }
};

struct Scenario {
  bool suitcase = false;
  bool person = false;
  double light_gain = 1.0;  // global illumination (e.g. 0.6 = dim)
  bool lamp_off = false;    // the world's lamp region darkened
  CameraEffects effects;
  std::uint64_t seed = 1;   // procedural surface detail and sensor noise
};

class WorldRenderer {
 public:
  // raw_size: the raw camera image; the model must pass dsp::validate()
  // (a programmer error otherwise: cv::Exception).
  WorldRenderer(const World& world, const dsp::CatadioptricModel& model, cv::Size raw_size, Scenario scenario);
  ~WorldRenderer();
  WorldRenderer(WorldRenderer&&) noexcept;
  WorldRenderer& operator=(WorldRenderer&&) noexcept;

  // Changes lighting, anomalies and effects; keeps the precomputed rays.
  void setScenario(const Scenario& scenario);
  const Scenario& scenario() const;

  // Raw catadioptric frame (CV_8UC3, raw_size) with the camera effects.
  // Deterministic for (seed, pose, t_s) and, with auto gain, the sequence of
  // previous calls.
  void renderRaw(const Pose2D& pose, double t_s, cv::Mat& raw_bgr);
  // Panorama in dsp::Unwarper's convention (CV_8UC3), no camera effects.
  // truth_mask (optional): CV_8UC1, 255 where a scenario object (suitcase,
  // person) is the first surface hit, else 0.
  void renderPanorama(const Pose2D& pose, double t_s, const dsp::PanoramaSpec& spec, cv::Mat& pano_bgr,
                      cv::Mat* truth_mask = nullptr);
  // Full-sphere equirectangular image (dsp::EquirectModel defaults: centre
  // column ahead, left-to-right turning right), no camera effects.
  void renderEquirect(const Pose2D& pose, double t_s, cv::Size size, cv::Mat& equirect_bgr);

  // The auto-gain state (1 = unity), for tests and logs.
  double currentGain() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vigil::drivers::sim
