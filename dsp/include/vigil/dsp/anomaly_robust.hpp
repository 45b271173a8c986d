#pragma once
// The `robust` anomaly method (ours, beyond the paper; docs/algorithms.md §6,
// docs/anomaly.md "Robust"). The paper's stated weakness is lighting: a
// dimmed room or a lamp switched off since teaching breaks the dense method's
// colour test. This method keeps the dense method's structure (per-scanline
// DP stereo between the reference, as the left image, and the live panorama,
// symmetric disparity range [-D, D], occlusions ignored, opening) and makes
// every stage invariant to a smooth multiplicative illumination change:
//
//  1. Both images become patch-normalised grey (paper §3.2, eq. 1, with a
//     small window): a gain that is locally constant cancels out.
//  2. dsp::DpStereo matches the two normalised images (its BT cost on them,
//     stored as 8-bit: 128 + z_scale * z).
//  3. Per matched pair a change score: |z_ref - z_live| (structure) plus, for
//     pixels bright enough in both, the L1 distance of their rg chromaticity
//     (colour without brightness, so a grey wall in front of a red suitcase
//     is found while a dimmed wall is not), plus the local texture (sigma /
//     mu) the live pixel lost, each divided by its threshold, averaged over
//     a small window; above 1 is a change. The DP wraps in azimuth.
//  4. With two bracketing references (detectBracketed), a live pixel is a
//     change only if it is one against both: what the robot's view differs
//     by from one reference alone (a misaligned reference, the far side of
//     a depth edge) is not an anomaly.
//  5. A morphological opening and a minimum connected-blob area, so that an
//     anomaly-free frame gives an empty mask (a false-alarm image is any
//     flagged pixel).
#include <array>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/anomaly_detector.hpp"
#include "vigil/dsp/dp_stereo.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/patch_normalise.hpp"

namespace vigil::dsp {

struct RobustAnomalyParams {
  // Disparity bound D in pixels either way; 0 = width / 22.5 at the first
  // detect(), as the dense method (32 at 720 px).
  int max_disparity = 0;
  // Patch normalisation of the grey images before matching and scoring.
  // Window: small, because a window straddling a depth edge sees different
  // surfaces from the two viewpoints. Floor: sensor noise on flat walls must
  // not become unit-variance texture.
  PatchNormaliseParams normalise{.window = 9, .sigma_floor = 4.0f};
  // 8-bit levels per unit of normalised intensity in the images the DP
  // matches (128 + z_scale * z, saturated): +-5 sigma fit in 0..255.
  double z_scale = 24.0;
  // The DP on the normalised images (min/max disparity are set from
  // max_disparity). Costs are in the DP's units: 3 x levels of the 8-bit
  // normalised image (grey counts its one channel three times).
  DpStereoParams stereo{
      .min_disparity = 0, .max_disparity = 0, .occlusion_cost = 60, .truncation = 60, .presmooth_sigma = 0.5};
  // Structure change: |z_ref - z_live| of a matched pair at which the score
  // reaches 1.
  double structure_threshold = 1.5;
  // Colour change: L1 distance of the rg chromaticities (r = R / (R+G+B),
  // g = G / (R+G+B), in 0..2) at which the score reaches 1; 0 = no colour
  // term. Only pixels whose R+G+B is at least chroma_min_sum in both images
  // count: chromaticity of dark pixels is noise (60, was 150: the corridor's
  // dark suitcase has R+G+B 110-150, and with chroma_neighbourhood the dark
  // pixels' noise raised no false alarm images).
  double chroma_threshold = 0.16;
  int chroma_min_sum = 60;
  // Compare the live pixel's chromaticity with the nearest of its partner's
  // and the reference pixels just above and below it, rather than the
  // partner's alone: the DP aligns rows only, and a patterned floor near the
  // robot also moves vertically when the robot is off the taught path
  // (measured: with chroma_min_sum 60 the partner alone flagged the office
  // carpet and Tsukuba's dark parallax regions).
  bool chroma_neighbourhood = true;
  // Texture change (ours): per matched pair |c_ref - c_live| / (c_ref +
  // c_live) of the local contrast c = max(sigma / (mu + texture_offset),
  // texture_floor), sigma and mu the grey level's over the normalisation
  // window: a gain that is locally constant cancels in sigma / mu, and,
  // unlike the structure term, the DP cannot align it away pixel by pixel
  // (a flat object before a patterned carpet matches the carpet's flat
  // spots; its window's contrast stays low against the carpet's). The
  // floor keeps flat walls and sensor noise at one value. Only texture
  // lost counts (textureRow). The value at which the score reaches 1; 0 =
  // no texture term. Measured on the simulated exports (docs/anomaly.md
  // "Recall"): at 1.5 with floor 0.08 the lab total fell 0.56 -> 0.53 (0.52
  // with the DP's azimuth wrap) with the dim / lamp-off false-alarm images
  // at most 4.5 %; at 1.0 it was 0.52 (without the wrap) but 6.5 % / 8.9 %
  // of the lab / office dim frames (the patrol's first metre, off the
  // route) flagged; at 0.5 / 0.7 up to 36 % / 22 %. Off by default: at 1.5
  // the closed loop's anomaly-free lab patrol, seed 6, alarmed once on the
  // floor (test_sim_anomaly, NoAlarmsWithoutAnomalies).
  double texture_threshold = 0.0;
  double texture_offset = 8.0;
  double texture_floor = 0.08;
  // Brightness change beyond the light (ours): per matched pair the log
  // ratio L = ln((grey_live + 8) / (grey_ref + 8)), minus the gain field G
  // that the lighting explains. G is the median of L per gain_cell x
  // gain_cell cell, then the median over gain_median_cells x
  // gain_median_cells cells (azimuth wraps), bilinear between cell centres:
  // a dimmed room or a lamp's pool covers many cells and moves G, an object
  // covering fewer than half of the neighbourhood does not, so a dark person
  // before a light wall stays a change while the same wall dimmed does not.
  // |L - G| at which the score reaches 1; 0 = no brightness term.
  // A cell keeps its own median when at least gain_support_cells others of
  // its neighbourhood lie within gain_support_log of it: a lamp's pool is
  // wide, so a cell at its edge has support on its own side, where the plain
  // neighbourhood median would snap it to the majority across the edge; an
  // object smaller than that many cells has none and is left to the median.
  double brightness_threshold = 0.0;
  // Colour change after the light (ours): the dense method's Manhattan RGB
  // distance of the matched pair with the live pixel divided by the gain
  // field, e^-G; the distance at which the score reaches 1; 0 = off.
  // Without hysteresis (seed_threshold 0) it replaces the score; with it,
  // a pixel whose colour score exceeds 1 is a candidate that a blob may grow
  // into, never a seed.
  double colour_threshold = 60.0;
  // A blob is kept only if at least this fraction of its pixels changed in
  // structure or colour by themselves (without the brightness term): the
  // pool of a lamp switched off is a dark blob with the wall's texture and
  // colour inside; an object changes them, at least along its outline.
  double min_evidence_fraction = 0.0;
  int gain_cell = 16;
  int gain_median_cells = 5;
  int gain_support_cells = 6;
  double gain_support_log = 0.15;
  // Side of the square window the score is averaged over (odd, 1 = none).
  int score_window = 5;
  // Opening of the change mask (odd, 1 = none), then blobs (8-connected)
  // with fewer pixels than min_blob_area are dropped (0 = keep all).
  int opening_size = 3;
  int min_blob_area = 30;
  // Hysteresis (0 = off: the one threshold above, score > 1). With it on, a
  // pixel is a candidate where its score (with two references, the smaller
  // of the two) exceeds grow_threshold; after the opening, a candidate blob
  // is kept only if at least min_seed_pixels of its pixels score above
  // seed_threshold (and it has min_blob_area pixels). Measured on the
  // simulated exports: an object's outline or colour gives a few strong
  // pixels while the rest of it scores above the background but below 1,
  // and anomaly-free frames rarely exceed 1.8 anywhere (the bracketed
  // score's maximum: 1.45 in normal light, 1.78 / 1.92 in the worst lab /
  // office lamp-off frame); so a high seed level finds small objects that
  // the 250 px blob filter dropped and the growth fills them. Seeds at 1.6
  // raised the office lamp-off false-alarm images to 4-6 %.
  double seed_threshold = 1.8;
  double grow_threshold = 0.85;
  int min_seed_pixels = 3;
  // Seeds only where the two references agree (ours; detectBracketed with
  // hysteresis). Where the two taught views already differ from each other,
  // the live view differs from both by parallax alone: a bookshelf a metre
  // away, seen 35 cm apart along the route, shifts and grows more than a
  // per-row DP explains, and so it does for a robot still 10-25 cm off the
  // taught path. The references' own score (other_reference as the live
  // view against reference) above agreement_threshold, dilated to
  // agreement_dilate x agreement_dilate, is their disagreement; with it, a
  // bracketed blob is kept only if at least agreed_min_seed_pixels of its
  // pixels outside the disagreement score above agreed_seed_threshold (the
  // blob may grow into it; seed_threshold and min_seed_pixels then serve
  // detect() alone). Measured on the simulated exports (docs/anomaly.md
  // "Where the references agree"): the false blobs lie 93 % inside the
  // disagreement (median), the objects' 0 %; so the seed level can drop to
  // 1.5 and the lab's total falls 0.55 -> 0.44 with every dim / lamp-off
  // set's false-alarm images within 3.6 %. 0 = off.
  double agreement_threshold = 0.85;
  int agreement_dilate = 5;
  double agreed_seed_threshold = 1.5;
  int agreed_min_seed_pixels = 5;
  // An upright blob is kept without seeds (ours; detectBracketed with the
  // references' agreement): at least upright_min_rows tall and
  // upright_min_aspect times as tall as wide (across the seam), its mean
  // score at least upright_min_mean. A person is about three times as tall
  // as wide at any range; the per-row DP explains the horizontal parallax
  // of vertical edges, and what it leaves behind lies along the rows (floor
  // patterns, shelf edges seen 35 cm apart). Measured on the simulated
  // exports (docs/anomaly.md "Upright blobs"): of the 14215 candidate blobs
  // after the opening, none false was upright at 2 / 15 rows / 0.8 in an
  // anomaly-free frame, while the lab's far walker (6-9 px wide, scores
  // 1.2-1.4) was, from the patrol's first frame. 1.5 rather than 2: lab
  // seed 1's walker, 11 columns by 21 rows, is locked 0.8 s sooner in the
  // closed loop, for one anomaly-free normal-light image in 291 with a
  // false blob on the exports (docs/anomaly.md "Two objects as one blob").
  // A mean of 0.75 rather than 0.8: lab seed 5's walker scores 0.70-0.79
  // at the patrol's start (locked 0.13 s, was 1.20; at 0.7 lab seeds 1 and 4
  // alarmed twice). 0 = off.
  double upright_min_aspect = 1.5;
  int upright_min_rows = 15;
  double upright_min_mean = 0.75;
  // Rows at the bottom of the panorama left out (0 = none): the floor right
  // around the robot, where the parallax of a patterned floor exceeds any
  // disparity bound and nothing the robot must report is only there.
  int ignore_bottom_rows = 16;
  // With hysteresis: the bottom rows may not seed a blob, but a blob seeded
  // above may grow into them (an object standing on the floor near the
  // robot reaches them; the floor's parallax alone seeds nothing).
  bool grow_into_bottom_rows = true;
  // With hysteresis and the colour test: a pixel whose colour score (the
  // smaller of the two references') exceeds this also seeds; 0 = colour
  // never seeds.
  double colour_seed_threshold = 0.0;
  // The panorama is 360 degrees: its last column is next to its first. With
  // azimuth_wrap the DP matches the images extended on both sides by
  // wrap_columns columns from the other side (0 = the disparity bound D),
  // and its disparities are cropped back (a partner beyond the border
  // wraps). Without it the DP leaves up to D border pixels unmatched at no
  // cost, so an object cut by the seam is "explained" as unmatched there.
  // The DP then costs (width + 2 * wrap_columns) / width of its time. Off
  // for images that are not panoramas (a stereo pair's borders do not
  // meet).
  bool azimuth_wrap = true;
  int wrap_columns = 0;
};

class RobustStereoDetector final : public AnomalyDetector {
 public:
  // Checks the parameters (ranges in the comments above, the DP costs as
  // DpStereo::create).
  static Expected<RobustStereoDetector> create(const RobustAnomalyParams& params = {});

  std::string_view name() const override { return "robust"; }
  // live, reference: CV_8UC3 or CV_8UC1, same size and type, at least
  // normalise.window columns. mask: CV_8UC1, live coordinates, 255 =
  // anomalous.
  void detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) override;
  // As detect(), flagging only what differs from both references; seeds
  // where they agree (agreement_threshold), their disagreement computed here
  // (in the rows where a pixel may seed: the same mask as
  // detectBracketedGiven with the whole map).
  void detectBracketed(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& other_reference,
                       cv::Mat& mask) override;
  // The same with the references' disagreement given (referenceDisagreement
  // of the same pair, aligned as they are): the firmware computes it once
  // per pair. An empty map: seeds as detect()'s.
  void detectBracketedGiven(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& other_reference,
                            const cv::Mat& disagreement, cv::Mat& mask) override;
  // CV_8UC1, 255 where other_reference differs from reference (see
  // agreement_threshold); empty when agreement_threshold is 0.
  void referenceDisagreement(const cv::Mat& reference, const cv::Mat& other_reference,
                             cv::Mat& disagreement) override;
  // The same map in rows [row0, row1] only, 0 elsewhere, computed on just
  // the rows those depend on: what detectBracketed computes for the rows
  // in which a pixel may seed.
  void referenceDisagreementRows(const cv::Mat& reference, const cv::Mat& other_reference, int row0, int row1,
                                 cv::Mat& disagreement);
  // Sets D (clamped to 1..255); takes effect at the next detect().
  void setMaxDisparity(int pixels) override;

  const RobustAnomalyParams& params() const { return params_; }
  int effectiveMaxDisparity() const { return active_max_disparity_; }
  // The change score (CV_32FC1, live coordinates, > 1 = change) against the
  // last reference compared, for display and tuning.
  const cv::Mat& score() const { return score_; }

 private:
  RobustAnomalyParams params_;
  // Azimuth wrap: the DP's inputs extended by wrap_ columns either side
  // (Prepared::wrapped) and its output before cropping.
  int wrap_ = 0;
  cv::Mat wrap_disparity_;
  cv::Mat wrap_occluded_;
  DpStereo stereo_;
  int active_max_disparity_ = 0;               // the D stereo_ was built with; 0 = not yet
  std::optional<PatchNormaliser> normaliser_;  // built at the first size
  // One image as the stages read it, prepared once per call however many
  // comparisons it takes part in: detectBracketed prepares the live view,
  // the reference and the other reference once each, the other reference
  // serving both as a reference of the live view and as the live side of
  // the references' disagreement.
  struct Prepared {
    cv::Mat planes;    // CV_8UC1: the colour channels as planes, rows c * height + y
    cv::Mat grey;      // CV_8UC1
    cv::Mat z;         // CV_32FC1: patch-normalised grey
    cv::Mat z8;        // the DP's 8-bit input, 128 + z_scale * z
    cv::Mat contrast;  // the texture term's local contrast (texture_threshold > 0 only)
    cv::Mat wrapped;   // z8 extended across the seam (azimuth wrap only)
    cv::Mat packed;    // live side: CV_32SC1, the pixel in a word, B | G << 8 | R << 16 (or grey)
    cv::Mat chroma;    // reference side: CV_32FC1 chromaticity planes, as planes (chroma_neighbourhood)
  };
  std::array<Prepared, 3> prepared_;  // the live view, the reference, the other reference
  cv::Mat log_ratio_;                 // CV_32FC1, live coordinates; NaN where unmatched
  cv::Mat gain_;                      // CV_32FC1, the lighting's share of log_ratio_
  bool reuse_gain_ = false;           // detectBracketed's second reference: gain_ and gain_k_ as they are
  cv::Mat gain_k_;                    // CV_32FC1, e^-G (bilinear between the cells' e^-G)
  std::vector<float> cell_values_;
  std::vector<float> cell_median_;
  std::vector<float> cell_gain_;
  std::vector<float> cell_gain_k_;
  std::vector<float> neighbourhood_;
  // estimateGain's bilinear step: per column its cells and weight, per row
  // of cells the values interpolated along x.
  std::vector<std::int32_t> gain_x0_;
  std::vector<std::int32_t> gain_x1_;
  std::vector<float> gain_tx_;
  std::vector<float> gain_rows_;
  cv::Mat disparity_;
  cv::Mat occluded_;
  cv::Mat pair_score_;
  cv::Mat pair_colour_;   // the colour test's score per pair (hysteresis only)
  cv::Mat colour_score_;  // its window mean
  cv::Mat score_;
  // scorePairs' rows in reference order: the live side gathered through the
  // disparities, and the scores before they are scattered back.
  enum PairSlot {
    kSlotZ,
    kSlotGainK,
    kSlotLogRatio,
    kSlotGain,
    kSlotScore,
    kSlotEvidence,
    kSlotColour,
    kSlotContrast,
    kPairSlots
  };
  std::vector<float> pair_rows_;         // kPairSlots x width
  std::vector<std::int32_t> partner_;    // width: the live x of each reference x
  std::vector<std::uint32_t> live_row_;  // width: packed_live_ gathered
  cv::Mat combined_;                     // CV_32FC1: the score the masks threshold (bracketed: min of both)
  cv::Mat combined_colour_;              // the same for the colour score
  cv::Mat change_;
  cv::Mat change_other_;
  cv::Mat disagreement_;        // detectBracketed's own referenceDisagreement
  cv::Mat disagreement_score_;  // the references' score (score_ stays the live view's)
  cv::Mat agreement_tmp_;
  cv::Mat opened_;
  cv::Mat evidence_;  // CV_8UC1, live coordinates: structure or colour changed
  cv::Mat morph_tmp_;
  std::vector<float> column_sum_;
  std::vector<std::int32_t> blob_stack_;
  std::vector<std::int32_t> blob_pixels_;

  RobustStereoDetector(const RobustAnomalyParams& params, DpStereo stereo);
  // The stereo range, the seam's columns and every buffer at the image's
  // size (allocates at the first size only).
  void setUp(const cv::Mat& image);
  // Planes, grey, normalisation and the DP's input of one image, with what
  // its side reads: the packed pixels (live side), the chromaticity
  // (reference side).
  void prepareImage(const cv::Mat& image, Prepared& out, bool live_side, bool reference_side);
  // The DP of rows [row0, row1) of live against reference (reference left,
  // docs/algorithms.md §6): disparity_, occluded_ in those rows.
  void matchRows(const Prepared& live, const Prepared& reference, int row0, int row1);
  // The per-pair scores of rows [row0, row1) (pair_score_, and unless
  // score_only pair_colour_ and evidence_).
  template <int C>
  void scorePairs(const Prepared& live, const Prepared& reference, int row0, int row1, bool score_only);
  void estimateGain();
  // The score of live against one reference (score_) and the change mask
  // (before cleaning).
  void changeAgainst(const Prepared& live, const Prepared& reference, cv::Mat& change);
  // Both references' score (other as the live view against reference) and
  // from it the disagreement, valid in rows [row0, row1] (the rest 0): the
  // DP, the scores and their window means on just the rows those depend on.
  void disagreementRows(const Prepared& reference, const Prepared& other, int row0, int row1,
                        cv::Mat& disagreement);
  // The three images of a bracketed call, the other reference's live side
  // too when it is compared with the reference.
  void prepareBracketed(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& other_reference,
                        bool other_as_live);
  // Live against both references: score_ (against reference), combined_
  // (the smaller of both), change_ (changed against both).
  void bracketedChange();
  bool hysteresis() const { return params_.seed_threshold > 0.0; }
  bool colourSeeds() const {
    return hysteresis() && params_.colour_threshold > 0.0 && params_.colour_seed_threshold > 0.0;
  }
  // The candidates opened into mask (the bottom rows cleared unless
  // blobs may grow into them).
  void openCandidates(cv::Mat& mask);
  int seedRows() const;  // the rows that may seed (above ignore_bottom_rows)
  // Whether pixel p scores as a seed at `level` (or by its colour score,
  // colour_seed_threshold): filterBlobs' test, and detectBracketed's for
  // the rows of the disagreement it computes.
  bool scoresAsSeed(const float* combined, int p, float level) const;
  // Whether the blob in blob_pixels_ is upright (upright_min_aspect).
  bool upright(const cv::Mat& combined, int w) const;
  // The blob filter on the opened mask; `combined` is the score the seeds
  // are taken from (hysteresis only); with a non-empty `disagreement` the
  // seeds are the agreed ones (agreement_threshold).
  void filterBlobs(const cv::Mat& combined, const cv::Mat& disagreement, cv::Mat& mask);
  bool agreement() const { return hysteresis() && params_.agreement_threshold > 0.0; }
};

}  // namespace vigil::dsp
