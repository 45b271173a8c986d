#pragma once
// Panorama geometry (docs/algorithms.md, "Coordinates and conventions").
//
// W columns of azimuth, H rows of elevation. Column u covers azimuth
// phi(u) = 360 deg * u / W, increasing to the robot's LEFT (counter-clockwise
// seen from above); column 0 is straight ahead. Row 0 is the HIGHEST
// elevation. Pixel centres sit at integer coordinates.

namespace vigil::dsp {

struct PanoramaSpec {
  int width = 360;
  int height = 64;
  double elevation_top_deg = 30.0;      // elevation at the centre of row 0
  double elevation_bottom_deg = -30.0;  // elevation at the centre of row height-1

  // Azimuth (deg, to the left of straight ahead) of a (fractional) column.
  double azimuthDeg(double column) const { return 360.0 * column / width; }
  // Elevation (deg) of a (fractional) row.
  double elevationDeg(double row) const {
    if (height <= 1) return elevation_top_deg;
    return elevation_top_deg + (elevation_bottom_deg - elevation_top_deg) * row / (height - 1);
  }
  double degreesPerColumn() const { return 360.0 / width; }
  bool valid() const { return width >= 8 && height >= 1 && elevation_top_deg > elevation_bottom_deg; }
};

}  // namespace vigil::dsp
