// Sim world rendering speed: one 640x480 raw catadioptric frame (closed loop
// at 15 Hz, >= 10x real time needs <= ~4 ms single-threaded) and the direct
// panoramas.
#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>

#include "vigil/drivers/sim/renderer.hpp"

namespace sim = vigil::drivers::sim;

namespace {

vigil::dsp::CatadioptricModel mirror() {
  vigil::dsp::CatadioptricModel m;
  m.cx_px = 320.0;
  m.cy_px = 240.0;
  m.r_inner_px = 45.0;
  m.r_outer_px = 230.0;
  m.elevation_inner_deg = -50.0;
  m.elevation_outer_deg = 30.0;
  return m;
}

sim::World load(const char* name) {
  auto w = sim::loadWorld(std::string(VIGIL_SOURCE_DIR) + "/config/worlds/" + name + ".toml");
  if (!w) throw std::runtime_error(w.error().message);
  return *w;
}

// state.range(0): 0 = lab, 1 = office, 2 = corridor.
const char* worldName(std::int64_t i) {
  return i == 0 ? "lab" : (i == 1 ? "office" : "corridor");
}

void run(benchmark::State& state, sim::Scenario scenario) {
  cv::setNumThreads(1);
  scenario.person = true;
  scenario.suitcase = true;
  sim::WorldRenderer r(load(worldName(state.range(0))), mirror(), {640, 480}, scenario);
  cv::Mat raw;
  double t = 0.0;
  for (auto _ : state) {
    // Moving along, so the bins change every frame.
    r.renderRaw({2.0 + 0.02 * (static_cast<int>(t * 15) % 200), 1.2, 0.1 * t}, t, raw);
    benchmark::DoNotOptimize(raw.data);
    t += 1.0 / 15.0;
  }
  state.SetLabel(worldName(state.range(0)));
}

void BM_RenderRaw_NoEffects(benchmark::State& state) {
  sim::Scenario s;
  s.effects = sim::CameraEffects::none();
  run(state, s);
}
BENCHMARK(BM_RenderRaw_NoEffects)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

void BM_RenderRaw_DefaultEffects(benchmark::State& state) {
  run(state, sim::Scenario{});
}
BENCHMARK(BM_RenderRaw_DefaultEffects)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

void BM_RenderRaw_EffectsAndJpeg(benchmark::State& state) {
  sim::Scenario s;
  s.effects.jpeg_quality = 85;
  run(state, s);
}
BENCHMARK(BM_RenderRaw_EffectsAndJpeg)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

void BM_RenderPanorama(benchmark::State& state) {
  cv::setNumThreads(1);
  sim::Scenario s;
  s.person = true;
  sim::WorldRenderer r(load("lab"), mirror(), {640, 480}, s);
  vigil::dsp::PanoramaSpec spec;
  spec.width = static_cast<int>(state.range(0));
  spec.height = static_cast<int>(state.range(1));
  cv::Mat pano, mask;
  double t = 0.0;
  for (auto _ : state) {
    r.renderPanorama({3.0, 1.2, 0.1 * t}, t, spec, pano, &mask);
    benchmark::DoNotOptimize(pano.data);
    t += 1.0 / 15.0;
  }
}
BENCHMARK(BM_RenderPanorama)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
