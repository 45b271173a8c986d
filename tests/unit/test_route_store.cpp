// The route file: round trip, corruption and truncation detection, crash
// safety of teaching, and the memory bound of patrol-time loading.
#include <gtest/gtest.h>
#include <malloc.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <array>
#include <chrono>
#include <csignal>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include <opencv2/core.hpp>

#include "test_data.hpp"
#include "vigil/app/route_store.hpp"

namespace {

using vigil::app::ReferenceWindowCache;
using vigil::app::RouteHeaderInfo;
using vigil::app::RouteImageCodec;
using vigil::app::RouteReader;
using vigil::app::RouteReferenceMeta;
using vigil::app::RouteWriter;
namespace fs = std::filesystem;

#if defined(__SANITIZE_ADDRESS__)
#define VIGIL_TEST_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define VIGIL_TEST_ASAN 1
#endif
#endif

#ifdef VIGIL_TEST_ASAN
extern "C" std::size_t __sanitizer_get_current_allocated_bytes();  // NOLINT: ASan's own interface
#endif

// Bytes currently allocated on the heap (ASan's allocator when it replaces
// malloc, glibc's arena statistics otherwise).
std::size_t heapInUse() {
#ifdef VIGIL_TEST_ASAN
  return __sanitizer_get_current_allocated_bytes();
#else
  const struct mallinfo2 mi = ::mallinfo2();
  return mi.uordblks + mi.hblkhd;
#endif
}

const std::string kToml =
    "# camera taught with\n[camera]\nmodel = \"mirror\"\ncentre_px = [640.5, 480.25]\nname = "
    "\"k\xc3\xa4mera\"\n";

RouteHeaderInfo realInfo(RouteImageCodec codec = RouteImageCodec::kPng) {
  RouteHeaderInfo info;
  info.images = {{"nav_grey", 360, 64, CV_8UC1}, {"anomaly_colour", 720, 128, CV_8UC3}};
  info.codec = codec;
  return info;
}

RouteHeaderInfo tinyInfo(RouteImageCodec codec = RouteImageCodec::kRaw) {
  RouteHeaderInfo info;
  info.images = {{"g", 16, 4, CV_8UC1}, {"c", 8, 2, CV_8UC3}};
  info.codec = codec;
  return info;
}

RouteReferenceMeta metaFor(std::uint32_t i) {
  RouteReferenceMeta m;
  m.index = i;
  m.distance_m = 0.35 * i + 1.0 / 3.0;
  m.x_m = std::cos(0.01 * i) * 10.0 - 1e-9 * i;
  m.y_m = std::sin(0.01 * i) * 10.0;
  m.heading_rad = -3.0 + 0.001 * i;
  m.capture_time_ns = 1'700'000'000'000'000'000LL + 66'666'667LL * i;
  return m;
}

// Noise: incompressible, so nothing can pass the round trip by accident.
std::vector<cv::Mat> noiseImages(const RouteHeaderInfo& info, std::uint32_t seed) {
  cv::RNG rng(seed + 1);
  std::vector<cv::Mat> out;
  for (const auto& spec : info.images) {
    cv::Mat m(spec.height_px, spec.width_px, spec.cv_type);
    rng.fill(m, cv::RNG::UNIFORM, 0, 256);
    out.push_back(m);
  }
  return out;
}

// A cheap structured image that still differs per reference (a panorama
// turned by a few columns, as the robot turning would) and names its
// reference in the first pixels, so that a window can be checked for
// holding the right ones.
std::vector<cv::Mat> patternImages(const RouteHeaderInfo& info, std::uint32_t i) {
  std::vector<cv::Mat> out;
  for (const auto& spec : info.images) {
    static std::map<std::tuple<int, int, int>, cv::Mat> bases;  // built once per spec: Debug+ASan is slow
    cv::Mat& base = bases[{spec.width_px, spec.height_px, spec.cv_type}];
    if (base.empty()) {
      base.create(spec.height_px, spec.width_px, spec.cv_type);
      const int cn = base.channels();
      for (int y = 0; y < base.rows; ++y) {
        auto* row = base.ptr<std::uint8_t>(y);
        for (int x = 0; x < base.cols * cn; ++x)
          row[x] = static_cast<std::uint8_t>((x / 5 + y * 3 + x * x / 97) & 0xff);
      }
    }
    const int shift = static_cast<int>((i * 7) % static_cast<std::uint32_t>(base.cols));
    cv::Mat m;
    if (shift == 0) {
      m = base.clone();
    } else {
      cv::hconcat(base.colRange(shift, base.cols), base.colRange(0, shift), m);
    }
    m.ptr<std::uint8_t>(0)[0] = static_cast<std::uint8_t>(i & 0xff);
    m.ptr<std::uint8_t>(0)[1] = static_cast<std::uint8_t>((i >> 8) & 0xff);
    out.push_back(m);
  }
  return out;
}

std::uint32_t markerOf(const cv::Mat& m) {
  return static_cast<std::uint32_t>(m.ptr<std::uint8_t>(0)[0]) |
         (static_cast<std::uint32_t>(m.ptr<std::uint8_t>(0)[1]) << 8);
}

bool identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0.0;
}

std::vector<char> readBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void writeBytes(const fs::path& p, const std::vector<char>& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Writes a route of `count` references whose images come from `images(i)`.
template <typename MakeImages>
void teach(const fs::path& route, const RouteHeaderInfo& info, std::uint32_t count, MakeImages images,
           const std::string& toml = kToml) {
  auto w = RouteWriter::create(route, toml, info);
  ASSERT_TRUE(w) << w.error().message;
  for (std::uint32_t i = 0; i < count; ++i) {
    const auto imgs = images(i);
    auto r = w->append(metaFor(i), imgs);
    ASSERT_TRUE(r) << r.error().message;
  }
  auto c = w->commit();
  ASSERT_TRUE(c) << c.error().message;
}

void expectSameMeta(const RouteReferenceMeta& a, const RouteReferenceMeta& b) {
  EXPECT_EQ(a.index, b.index);
  EXPECT_EQ(a.distance_m, b.distance_m);
  EXPECT_EQ(a.x_m, b.x_m);
  EXPECT_EQ(a.y_m, b.y_m);
  EXPECT_EQ(a.heading_rad, b.heading_rad);
  EXPECT_EQ(a.capture_time_ns, b.capture_time_ns);
}

class RouteRoundTrip : public ::testing::TestWithParam<RouteImageCodec> {};

TEST_P(RouteRoundTrip, PosesTomlAndImagesComeBackIdentical) {
  const auto dir = vigil::test::scratchDir(std::string("route_round_trip_") +
                                           (GetParam() == RouteImageCodec::kPng ? "png" : "raw"));
  const auto route = dir / "route.vgr";
  const auto info = realInfo(GetParam());
  constexpr std::uint32_t kCount = 12;
  teach(route, info, kCount, [&](std::uint32_t i) { return noiseImages(info, i); });
  ASSERT_FALSE(fs::exists(RouteWriter::tempPathFor(route)));

  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  EXPECT_EQ(reader->header().format_version, vigil::app::kRouteFormatVersion);
  EXPECT_EQ(reader->header().camera_config_toml, kToml);
  EXPECT_EQ(reader->header().info.codec, GetParam());
  ASSERT_EQ(reader->header().info.images.size(), info.images.size());
  for (std::size_t k = 0; k < info.images.size(); ++k) {
    EXPECT_EQ(reader->header().info.images[k].name, info.images[k].name);
    EXPECT_EQ(reader->header().info.images[k].width_px, info.images[k].width_px);
    EXPECT_EQ(reader->header().info.images[k].height_px, info.images[k].height_px);
    EXPECT_EQ(reader->header().info.images[k].cv_type, info.images[k].cv_type);
  }
  EXPECT_EQ(reader->bytesPerReference(), 360u * 64u + 720u * 128u * 3u);
  ASSERT_EQ(reader->count(), kCount);
  // Load in a scrambled order: records are independent of each other.
  for (std::uint32_t j = 0; j < kCount; ++j) {
    const std::uint32_t i = (j * 5) % kCount;
    expectSameMeta(reader->meta(i), metaFor(i));
    std::vector<cv::Mat> got;
    auto r = reader->loadImages(i, got);
    ASSERT_TRUE(r) << r.error().message;
    const auto want = noiseImages(info, i);
    ASSERT_EQ(got.size(), want.size());
    for (std::size_t k = 0; k < want.size(); ++k)
      EXPECT_TRUE(identical(got[k], want[k])) << "ref " << i << " image " << k;
  }
  std::vector<cv::Mat> none;
  EXPECT_FALSE(reader->loadImages(kCount, none));
}

INSTANTIATE_TEST_SUITE_P(Codecs, RouteRoundTrip,
                         ::testing::Values(RouteImageCodec::kPng, RouteImageCodec::kRaw));

TEST(RouteWriter, StoresImageRoisAndNonContinuousMats) {
  const auto dir = vigil::test::scratchDir("route_roi");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo(RouteImageCodec::kRaw);
  const auto big = noiseImages(
      RouteHeaderInfo{{{"g", 40, 10, CV_8UC1}, {"c", 20, 10, CV_8UC3}}, RouteImageCodec::kRaw}, 9);
  std::vector<cv::Mat> rois = {big[0](cv::Rect(3, 2, 16, 4)), big[1](cv::Rect(1, 5, 8, 2))};
  ASSERT_FALSE(rois[0].isContinuous());
  teach(route, info, 1, [&](std::uint32_t) { return rois; });
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  std::vector<cv::Mat> got;
  ASSERT_TRUE(reader->loadImages(0, got));
  EXPECT_TRUE(identical(got[0], rois[0]));
  EXPECT_TRUE(identical(got[1], rois[1]));
}

TEST(RouteReader, EveryFlippedByteIsDetected) {
  const auto dir = vigil::test::scratchDir("route_flip_all");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 4, [&](std::uint32_t i) { return noiseImages(info, i); });
  const auto good = readBytes(route);
  std::vector<vigil::app::RouteRecordSpan> spans;
  {
    auto reader = RouteReader::open(route);
    ASSERT_TRUE(reader) << reader.error().message;
    for (std::size_t i = 0; i < reader->count(); ++i) spans.push_back(reader->recordSpan(i));
  }
  const auto damaged = dir / "damaged.vgr";
  for (std::size_t at = 0; at < good.size(); ++at) {
    auto bad = good;
    bad[at] = static_cast<char>(bad[at] ^ 0x10);
    writeBytes(damaged, bad);
    auto reader = RouteReader::open(damaged);
    ASSERT_FALSE(reader) << "flipped byte " << at << " of " << good.size() << " went unnoticed";
    const auto& msg = reader.error().message;
    EXPECT_NE(msg.find(damaged.string()), std::string::npos) << msg;
    for (std::size_t i = 0; i < spans.size(); ++i) {
      if (at >= spans[i].offset_bytes && at < spans[i].offset_bytes + spans[i].size_bytes) {
        EXPECT_NE(msg.find("record " + std::to_string(i) + " "), std::string::npos)
            << "byte " << at << ": " << msg;
      }
    }
  }
}

TEST(RouteReader, CorruptedRecordIsNamed) {
  const auto dir = vigil::test::scratchDir("route_flip_named");
  const auto route = dir / "route.vgr";
  const auto info = realInfo();
  teach(route, info, 20, [&](std::uint32_t i) { return patternImages(info, i); });
  vigil::app::RouteRecordSpan span;
  {
    auto reader = RouteReader::open(route);
    ASSERT_TRUE(reader) << reader.error().message;
    span = reader->recordSpan(17);
  }
  auto bytes = readBytes(route);
  // In the middle of the colour panorama's PNG stream.
  bytes[span.offset_bytes + span.size_bytes * 3 / 4] ^= 0x01;
  writeBytes(route, bytes);
  auto reader = RouteReader::open(route);
  ASSERT_FALSE(reader);
  EXPECT_EQ(reader.error().message,
            "route file " + route.string() + ": record 17 checksum mismatch (torn or corrupted)");
}

TEST(RouteReader, CorruptionAfterOpenIsCaughtByLoad) {
  const auto dir = vigil::test::scratchDir("route_flip_after_open");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 3, [&](std::uint32_t i) { return noiseImages(info, i); });
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  // Damage the same inode in place (as a failing medium would).
  const auto span = reader->recordSpan(1);
  {
    std::fstream f(route, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(static_cast<std::streamoff>(span.offset_bytes + span.size_bytes - 9));
    f.put('\x7f');
  }
  std::vector<cv::Mat> got;
  EXPECT_TRUE(reader->loadImages(0, got));
  auto r = reader->loadImages(1, got);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("record 1 checksum mismatch"), std::string::npos) << r.error().message;
}

TEST(RouteReader, RefusesBytesThatNoRecordCovers) {
  const auto dir = vigil::test::scratchDir("route_gap");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 2, [&](std::uint32_t i) { return noiseImages(info, i); });
  std::uint64_t index_offset = 0;
  {
    auto reader = RouteReader::open(route);
    ASSERT_TRUE(reader) << reader.error().message;
    index_offset = reader->recordSpan(1).offset_bytes + reader->recordSpan(1).size_bytes;
  }
  // Forge a file with 4 stray bytes before the index and a footer that
  // points past them with a valid checksum (footer: "VIGILEND", u64
  // index_offset, ..., CRC32 of its first 28 bytes).
  auto bytes = readBytes(route);
  bytes.insert(bytes.begin() + static_cast<std::ptrdiff_t>(index_offset), 4, '\0');
  const std::size_t footer = bytes.size() - 32;
  for (int k = 0; k < 8; ++k) {
    bytes[footer + 8 + static_cast<std::size_t>(k)] =
        static_cast<char>(((index_offset + 4) >> (8 * k)) & 0xff);
  }
  const auto crc =
      static_cast<std::uint32_t>(::crc32(0UL, reinterpret_cast<const Bytef*>(bytes.data() + footer), 28));
  for (int k = 0; k < 4; ++k)
    bytes[footer + 28 + static_cast<std::size_t>(k)] = static_cast<char>((crc >> (8 * k)) & 0xff);
  const auto forged = dir / "forged.vgr";
  writeBytes(forged, bytes);
  auto r = RouteReader::open(forged);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("4 unindexed bytes"), std::string::npos) << r.error().message;
}

TEST(RouteReader, TruncatedFileFailsCleanly) {
  const auto dir = vigil::test::scratchDir("route_truncated");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 3, [&](std::uint32_t i) { return noiseImages(info, i); });
  const auto good = readBytes(route);
  const auto cut = dir / "cut.vgr";
  // Every length short of the whole file.
  for (std::size_t n = 0; n < good.size(); ++n) {
    writeBytes(cut, std::vector<char>(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n)));
    auto reader = RouteReader::open(cut);
    ASSERT_FALSE(reader) << "truncated to " << n << " of " << good.size() << " bytes, yet opened";
    EXPECT_NE(reader.error().message.find(cut.string()), std::string::npos);
  }
  // And a larger PNG route cut at a few places, including record boundaries.
  const auto big = dir / "big.vgr";
  const auto real = realInfo();
  teach(big, real, 6, [&](std::uint32_t i) { return patternImages(real, i); });
  const auto bytes = readBytes(big);
  std::vector<std::size_t> cuts = {
      1, 15, 16, 100, bytes.size() / 2, bytes.size() - 33, bytes.size() - 32, bytes.size() - 1};
  {
    auto reader = RouteReader::open(big);
    ASSERT_TRUE(reader) << reader.error().message;
    for (std::size_t i = 0; i < reader->count(); ++i) {
      const auto s = reader->recordSpan(i);
      cuts.push_back(s.offset_bytes);
      cuts.push_back(s.offset_bytes + s.size_bytes);
    }
  }
  for (const auto n : cuts) {
    writeBytes(cut, std::vector<char>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n)));
    auto reader = RouteReader::open(cut);
    ASSERT_FALSE(reader) << "cut at " << n;
    EXPECT_NE(reader.error().message.find("truncated"), std::string::npos) << reader.error().message;
  }
}

TEST(RouteReader, RefusesNewerFormatAndForeignFiles) {
  const auto dir = vigil::test::scratchDir("route_versions");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 2, [&](std::uint32_t i) { return noiseImages(info, i); });
  auto bytes = readBytes(route);
  // The preamble is the compatibility promise: magic, u32 version, CRC32 of both.
  bytes[8] = 2;
  const auto crc = static_cast<std::uint32_t>(::crc32(0UL, reinterpret_cast<const Bytef*>(bytes.data()), 12));
  for (int k = 0; k < 4; ++k)
    bytes[12 + static_cast<std::size_t>(k)] = static_cast<char>((crc >> (8 * k)) & 0xff);
  const auto newer = dir / "newer.vgr";
  writeBytes(newer, bytes);
  auto r = RouteReader::open(newer);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("format version 2 is newer than this firmware reads (1)"),
            std::string::npos)
      << r.error().message;

  const auto missing = dir / "missing.vgr";
  r = RouteReader::open(missing);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "route file " + missing.string() + ": cannot open: No such file or directory");

  const auto empty = dir / "empty.vgr";
  writeBytes(empty, {});
  EXPECT_FALSE(RouteReader::open(empty));

  const auto text = dir / "text.vgr";
  const std::string toml = "[camera]\nmodel = \"mirror\"\n# not a route at all, just long enough\n";
  writeBytes(text, std::vector<char>(toml.begin(), toml.end()));
  r = RouteReader::open(text);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("not a Vigil route file"), std::string::npos);

  r = RouteReader::open(dir);
  ASSERT_FALSE(r);
}

TEST(RouteWriter, DestroyedWithoutCommitLeavesPreviousRoute) {
  const auto dir = vigil::test::scratchDir("route_no_commit");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 3, [&](std::uint32_t i) { return noiseImages(info, i); });
  const auto before = readBytes(route);
  {
    auto w = RouteWriter::create(route, "[camera]\nother = 1\n", info);
    ASSERT_TRUE(w) << w.error().message;
    for (std::uint32_t i = 0; i < 5; ++i) ASSERT_TRUE(w->append(metaFor(i), noiseImages(info, 100 + i)));
    EXPECT_TRUE(fs::exists(RouteWriter::tempPathFor(route)));
    EXPECT_EQ(readBytes(route), before);  // untouched while teaching
  }
  EXPECT_FALSE(fs::exists(RouteWriter::tempPathFor(route)));
  EXPECT_EQ(readBytes(route), before);
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  EXPECT_EQ(reader->count(), 3u);
  EXPECT_EQ(reader->header().camera_config_toml, kToml);
}

TEST(RouteWriter, KilledMidTeachLeavesPreviousRoute) {
  const auto dir = vigil::test::scratchDir("route_killed");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 3, [&](std::uint32_t i) { return noiseImages(info, i); });
  const auto before = readBytes(route);

  const pid_t child = ::fork();
  ASSERT_GE(child, 0) << std::strerror(errno);
  if (child == 0) {
    // No gtest and no destructors here: report failures by exit code, then
    // die the way a power cut or the OOM killer would.
    auto w = RouteWriter::create(route, "[camera]\nother = 1\n", info);
    if (!w) ::_exit(3);
    for (std::uint32_t i = 0; i < 7; ++i) {
      if (!w->append(metaFor(i), noiseImages(info, 200 + i))) ::_exit(4);
    }
    ::kill(::getpid(), SIGKILL);
    ::_exit(5);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
      << "child exited with " << (WIFEXITED(status) ? WEXITSTATUS(status) : -1);

  const auto temp = RouteWriter::tempPathFor(route);
  ASSERT_TRUE(fs::exists(temp));  // the kill left it behind
  EXPECT_GT(fs::file_size(temp), 0u);
  auto torn = RouteReader::open(temp);
  ASSERT_FALSE(torn);
  EXPECT_NE(torn.error().message.find("never committed"), std::string::npos) << torn.error().message;

  EXPECT_EQ(readBytes(route), before);
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  EXPECT_EQ(reader->count(), 3u);

  // The next teach overwrites the stale temp file and commits normally.
  teach(
      route, info, 2, [&](std::uint32_t i) { return noiseImages(info, 300 + i); }, "[camera]\nnew = 1\n");
  EXPECT_FALSE(fs::exists(temp));
  auto after = RouteReader::open(route);
  ASSERT_TRUE(after) << after.error().message;
  EXPECT_EQ(after->count(), 2u);
  EXPECT_EQ(after->header().camera_config_toml, "[camera]\nnew = 1\n");
}

TEST(RouteWriter, ExistingRouteIsReplacedOnlyOnCommit) {
  const auto dir = vigil::test::scratchDir("route_replace");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 3, [&](std::uint32_t i) { return noiseImages(info, i); });

  auto w = RouteWriter::create(route, "[camera]\nnew = 1\n", info);
  ASSERT_TRUE(w) << w.error().message;
  for (std::uint32_t i = 0; i < 4; ++i) ASSERT_TRUE(w->append(metaFor(i), noiseImages(info, 50 + i)));
  {
    auto old = RouteReader::open(route);
    ASSERT_TRUE(old) << old.error().message;
    EXPECT_EQ(old->count(), 3u);
    EXPECT_EQ(old->header().camera_config_toml, kToml);
  }
  // A reader opened before the commit keeps reading the old route.
  auto held = RouteReader::open(route);
  ASSERT_TRUE(held);
  auto c = w->commit();
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_FALSE(w->append(metaFor(4), noiseImages(info, 54)));
  EXPECT_FALSE(w->commit());

  auto now = RouteReader::open(route);
  ASSERT_TRUE(now) << now.error().message;
  EXPECT_EQ(now->count(), 4u);
  EXPECT_EQ(now->header().camera_config_toml, "[camera]\nnew = 1\n");
  std::vector<cv::Mat> got;
  ASSERT_TRUE(now->loadImages(3, got));
  EXPECT_TRUE(identical(got[1], noiseImages(info, 53)[1]));
  ASSERT_TRUE(held->loadImages(2, got));
  EXPECT_TRUE(identical(got[1], noiseImages(info, 2)[1]));
}

TEST(RouteWriter, MovedWriterKeepsTeaching) {
  const auto dir = vigil::test::scratchDir("route_moved_writer");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  auto created = RouteWriter::create(route, kToml, info);
  ASSERT_TRUE(created) << created.error().message;
  ASSERT_TRUE(created->append(metaFor(0), noiseImages(info, 0)));
  RouteWriter w = std::move(*created);
  { [[maybe_unused]] auto gone = std::move(created); }  // the moved-from writer must not remove the file
  ASSERT_TRUE(fs::exists(RouteWriter::tempPathFor(route)));
  ASSERT_TRUE(w.append(metaFor(1), noiseImages(info, 1)));
  ASSERT_TRUE(w.commit());
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  EXPECT_EQ(reader->count(), 2u);
  RouteReader moved = std::move(*reader);
  std::vector<cv::Mat> got;
  ASSERT_TRUE(moved.loadImages(1, got));
  EXPECT_TRUE(identical(got[0], noiseImages(info, 1)[0]));
}

TEST(RouteWriter, SecondWriterOnTheSameRouteIsRefused) {
  const auto dir = vigil::test::scratchDir("route_two_writers");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  auto first = RouteWriter::create(route, kToml, info);
  ASSERT_TRUE(first) << first.error().message;
  ASSERT_TRUE(first->append(metaFor(0), noiseImages(info, 0)));
  auto second = RouteWriter::create(route, kToml, info);
  ASSERT_FALSE(second);
  EXPECT_NE(second.error().message.find("another writer"), std::string::npos) << second.error().message;
  // The refused writer must not have removed or truncated the first one's file.
  ASSERT_TRUE(first->append(metaFor(1), noiseImages(info, 1)));
  ASSERT_TRUE(first->commit());
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  EXPECT_EQ(reader->count(), 2u);
}

TEST(RouteWriter, RefusesBadInputWithoutLosingTheRoute) {
  const auto dir = vigil::test::scratchDir("route_bad_input");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo();
  teach(route, info, 2, [&](std::uint32_t i) { return noiseImages(info, i); });
  const auto before = readBytes(route);

  EXPECT_FALSE(RouteWriter::create(route, kToml, RouteHeaderInfo{}));
  EXPECT_FALSE(
      RouteWriter::create(route, kToml, RouteHeaderInfo{{{"x", 4, 4, CV_32FC1}}, RouteImageCodec::kPng}));
  EXPECT_FALSE(RouteWriter::create(dir / "no_such_dir" / "r.vgr", kToml, info));

  auto w = RouteWriter::create(route, kToml, info);
  ASSERT_TRUE(w) << w.error().message;
  EXPECT_FALSE(w->commit());  // nothing taught: the old route stays
  auto bad_index = metaFor(1);
  EXPECT_FALSE(w->append(bad_index, noiseImages(info, 0)));
  auto imgs = noiseImages(info, 0);
  EXPECT_FALSE(w->append(metaFor(0), std::span<const cv::Mat>(imgs).first(1)));
  auto wrong = imgs;
  wrong[1] = cv::Mat(2, 8, CV_8UC1, cv::Scalar(0));
  EXPECT_FALSE(w->append(metaFor(0), wrong));
  auto not_finite = metaFor(0);
  not_finite.x_m = std::nan("");
  EXPECT_FALSE(w->append(not_finite, imgs));
  ASSERT_TRUE(w->append(metaFor(0), imgs));
  auto backwards = metaFor(1);
  backwards.distance_m = -1.0;
  const auto err = w->append(backwards, imgs);
  ASSERT_FALSE(err);
  EXPECT_NE(err.error().message.find("reference 1"), std::string::npos) << err.error().message;
  EXPECT_EQ(readBytes(route), before);
  // The writer is still good after refused input.
  ASSERT_TRUE(w->append(metaFor(1), imgs));
  ASSERT_TRUE(w->commit());
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;
  EXPECT_EQ(reader->count(), 2u);
}

TEST(ReferenceWindowCache, MovingTheWindowLoadsOnlyWhatComesIn) {
  const auto dir = vigil::test::scratchDir("route_window");
  const auto route = dir / "route.vgr";
  const auto info = tinyInfo(RouteImageCodec::kPng);
  teach(route, info, 30, [&](std::uint32_t i) { return patternImages(info, i); });
  auto reader = RouteReader::open(route);
  ASSERT_TRUE(reader) << reader.error().message;

  ReferenceWindowCache cache(*reader, 8);
  EXPECT_TRUE(cache.empty());
  EXPECT_EQ(cache.find(0), nullptr);
  ASSERT_TRUE(cache.centreOn(0, 3));  // clipped at the start: [0, 3]
  EXPECT_EQ(cache.first(), 0u);
  EXPECT_EQ(cache.last(), 3u);
  EXPECT_EQ(cache.residentCount(), 4u);
  EXPECT_EQ(cache.loadCount(), 4u);
  ASSERT_TRUE(cache.setWindow(2, 9));
  EXPECT_EQ(cache.loadCount(), 10u);  // 4..9 came in
  EXPECT_EQ(cache.find(1), nullptr);
  for (std::size_t i = 2; i <= 9; ++i) {
    const auto* imgs = cache.find(i);
    ASSERT_NE(imgs, nullptr) << i;
    EXPECT_EQ(markerOf((*imgs)[0]), i);
    EXPECT_EQ(markerOf((*imgs)[1]), i);
  }
  ASSERT_TRUE(cache.setWindow(3, 10));
  EXPECT_EQ(cache.loadCount(), 11u);
  EXPECT_EQ(cache.residentCount(), 8u);
  EXPECT_EQ(markerOf((*cache.find(10))[0]), 10u);
  EXPECT_FALSE(cache.setWindow(3, 11));   // 9 > capacity
  EXPECT_FALSE(cache.setWindow(25, 30));  // past the end
  EXPECT_FALSE(cache.centreOn(30, 1));
  ASSERT_TRUE(cache.centreOn(29, 3));  // clipped at the end: [26, 29]
  EXPECT_EQ(cache.residentCount(), 4u);
  EXPECT_EQ(cache.find(10), nullptr);
  EXPECT_EQ(markerOf((*cache.find(29))[1]), 29u);
  EXPECT_EQ(cache.residentBytes(), 4 * reader->bytesPerReference());
  EXPECT_EQ(cache.peakResidentBytes(), 8 * reader->bytesPerReference());
}

// A long route: opening it and walking a window along it holds memory for
// the window, not for the route.
TEST(ReferenceWindowCache, MemoryIsBoundedByTheWindowNotTheRoute) {
  const auto dir = vigil::test::scratchDir("route_memory");
  const auto route = dir / "long.vgr";
  const auto info = realInfo();
  constexpr std::uint32_t kCount = 1000;  // 0.3 GB of decoded images; 2000 takes ~20 s under Debug+ASan
  const auto t0 = std::chrono::steady_clock::now();
  teach(route, info, kCount, [&](std::uint32_t i) { return patternImages(info, i); });
  const auto t1 = std::chrono::steady_clock::now();

  const std::size_t heap_before = heapInUse();
  auto reader = RouteReader::open(route);
  const auto t2 = std::chrono::steady_clock::now();
  ASSERT_TRUE(reader) << reader.error().message;
  ASSERT_EQ(reader->count(), kCount);
  const std::size_t per_reference = reader->bytesPerReference();
  const std::size_t route_image_bytes = per_reference * kCount;
  // The reader keeps a pose table and an index: well under 1 kB per reference.
  const std::size_t heap_after_open = heapInUse() - heap_before;
  EXPECT_LT(heap_after_open, 64 * 1024 + kCount * 160) << "opening held " << heap_after_open << " bytes";

  constexpr std::size_t kHalf = 10;
  ReferenceWindowCache cache(*reader);  // 2 x 11
  const std::size_t window_bytes = cache.capacity() * per_reference;
  std::size_t heap_peak = 0;
  for (std::size_t i = 0; i < kCount; ++i) {
    ASSERT_TRUE(cache.centreOn(i, kHalf)) << i;
    ASSERT_LE(cache.residentCount(), cache.capacity());
    ASSERT_LE(cache.residentBytes(), window_bytes);
    const auto* here = cache.find(i);
    ASSERT_NE(here, nullptr);
    ASSERT_EQ(markerOf((*here)[1]), i & 0xffff);
    heap_peak = std::max(heap_peak, heapInUse() - heap_before);
  }
  const auto t3 = std::chrono::steady_clock::now();
  EXPECT_EQ(cache.loadCount(), kCount);  // each reference decoded exactly once on the way
  EXPECT_LE(cache.peakResidentBytes(), window_bytes);
  // Decoded images plus the reader's tables plus slack for OpenCV's own
  // buffers: nowhere near the route's image bytes.
  EXPECT_LT(heap_peak, window_bytes + heap_after_open + (2u << 20)) << "heap peak " << heap_peak;
  EXPECT_LT(heap_peak, route_image_bytes / 20);

  const auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  std::cout << "[ route    ] " << kCount << " references, " << fs::file_size(route) / kCount
            << " bytes per reference on disk (decoded " << per_reference << ")\n"
            << "[ route    ] teach " << ms(t0, t1) << " ms, open+verify " << ms(t1, t2) << " ms, walk "
            << ms(t2, t3) << " ms\n"
            << "[ route    ] heap after open " << heap_after_open << " B, peak while walking " << heap_peak
            << " B, window bound " << window_bytes << " B, route images " << route_image_bytes << " B\n";
}

}  // namespace
