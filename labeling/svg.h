#pragma once
// A small SVG plot writer for the audit report (labeling/audit.h): scatter,
// lines, shaded bands, bars, histograms and reliability diagrams, with
// axes, ticks and a legend. Output is a self-contained <svg> element to
// inline into HTML (no scripts, no external references except an optional
// background image given by the caller). Text is XML-escaped and every
// number is written with a fixed number of decimals (FormatNumber), so the
// same plot always gives the same bytes.
//
// Every data mark (point, bar, line, band, image overlay) carries
// class="mark", so a test can count what was drawn.

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace seereach::svg {

// &, <, >, " and ' as entities.
std::string EscapeXml(std::string_view text);

// Fixed-point with `decimals` digits, trailing zeros (and a trailing '.')
// removed, "-0" written as "0". Non-finite values are a bug (checked).
std::string FormatNumber(double value, int decimals = 2);

// About `target` round tick values (1, 2 or 5 times a power of ten) covering
// [lo, hi].
std::vector<double> NiceTicks(double lo, double hi, int target = 5);

// Colours used across the report, by meaning.
inline constexpr const char* kColourHelps = "#1b9e77";      // s = +1
inline constexpr const char* kColourHurts = "#d95f02";      // s = -1
inline constexpr const char* kColourAmbiguous = "#7570b3";  // s = 0
inline constexpr const char* kColourNearAxis = "#d95f02";
inline constexpr const char* kColourLateral = "#1b9e77";
inline constexpr const char* kColourDistant = "#7570b3";
inline constexpr const char* kColourNone = "#999999";
inline constexpr const char* kColourBand = "#fdd49e";

class Plot {
 public:
  Plot(std::string title, std::string x_label, std::string y_label, int width_px = 460, int height_px = 300);

  // Axis ranges; unset ranges cover the data (with 5 % padding).
  void SetXRange(double lo, double hi);
  void SetYRange(double lo, double hi);
  // Same scale on both axes (image overlays).
  void SetEqualAspect(bool equal) { equal_aspect_ = equal; }
  // Image coordinates: y grows downwards.
  void SetYDown(bool down) { y_down_ = down; }
  void SetShowAxes(bool show) { show_axes_ = show; }
  // Tick labels of one axis off (categorical axes), gridlines kept.
  void SetShowXTicks(bool show) { show_x_ticks_ = show; }
  void SetShowYTicks(bool show) { show_y_ticks_ = show; }
  // Marks are clipped to the data rectangle (image overlays).
  void SetClipToFrame(bool clip) { clip_ = clip; }

  void AddPoint(double x, double y, const std::string& colour, double radius_px = 3, std::string tooltip = "");
  void AddLine(double x0, double y0, double x1, double y1, const std::string& colour, double width_px = 1.5,
               bool dashed = false);
  void AddPolyline(std::vector<std::pair<double, double>> points, const std::string& colour, double width_px = 1.5,
                   bool closed = false);
  // A filled polygon in data coordinates.
  void AddBand(std::vector<std::pair<double, double>> polygon, const std::string& fill, double opacity = 0.5);
  void AddBar(double x0, double x1, double y0, double y1, const std::string& fill, std::string tooltip = "");
  // An ellipse with centre (x, y), semi-axes a, b (data units) and the
  // angle of the a axis from +x in degrees (in screen orientation).
  void AddEllipse(double x, double y, double a, double b, double angle_deg, const std::string& colour,
                  double width_px = 1.5);
  void AddText(double x, double y, std::string text, const std::string& colour = "#333333");
  // A background image spanning the data rectangle [x0, x1] × [y0, y1].
  void SetImage(std::string href, double x0, double y0, double x1, double y1);
  void AddLegend(std::string label, const std::string& colour);

  std::string Render() const;

 private:
  enum class MarkKind { kPoint, kLine, kPolyline, kBand, kBar, kEllipse, kText };
  struct Mark {
    MarkKind kind = MarkKind::kPoint;
    std::vector<std::pair<double, double>> xy;  // data coordinates
    std::string colour;
    double size = 0;  // radius or stroke width, px
    double a = 0, b = 0, angle_deg = 0;
    bool flag = false;  // dashed line / closed polyline
    double opacity = 1;
    std::string text;  // tooltip or label
  };
  struct Frame;
  Frame ComputeFrame() const;

  std::string title_, x_label_, y_label_;
  int width_px_, height_px_;
  std::optional<std::pair<double, double>> x_range_, y_range_;
  bool equal_aspect_ = false;
  bool y_down_ = false;
  bool show_axes_ = true;
  bool show_x_ticks_ = true;
  bool show_y_ticks_ = true;
  bool clip_ = false;
  std::vector<Mark> marks_;
  std::vector<std::pair<std::string, std::string>> legend_;
  struct Image {
    std::string href;
    double x0, y0, x1, y1;
  };
  std::optional<Image> image_;
};

// A histogram of `values` over `num_bins` equal-width bins of [lo, hi]
// (values outside are clamped into the end bins).
std::string Histogram(const std::string& title, const std::string& x_label, const std::vector<double>& values,
                      int num_bins, double lo, double hi, const std::string& colour);

// Bars with category labels under them.
std::string BarChart(const std::string& title, const std::string& y_label, const std::vector<std::string>& labels,
                     const std::vector<double>& values, const std::vector<std::string>& colours);

// One series of a reliability diagram: per bin, mean predicted probability
// and observed frequency; the marker area follows the bin's count.
struct ReliabilitySeries {
  std::string label;
  std::string colour;
  std::vector<double> mean_predicted, observed_frequency;
  std::vector<int> counts;
};
std::string ReliabilityDiagram(const std::string& title, const std::vector<ReliabilitySeries>& series);

}  // namespace seereach::svg
