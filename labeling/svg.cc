#include "labeling/svg.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "core/error.h"

namespace seereach::svg {

std::string EscapeXml(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string FormatNumber(double value, int decimals) {
  SEEREACH_CHECK(std::isfinite(value), "svg: non-finite number");
  SEEREACH_CHECK(decimals >= 0 && decimals <= 12, "svg: decimals out of range");
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  std::string s = buffer;
  if (s.find('.') != std::string::npos) {
    while (s.back() == '0') s.pop_back();
    if (s.back() == '.') s.pop_back();
  }
  if (s == "-0") s = "0";
  return s;
}

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!(hi > lo) || target < 1) {
    ticks.push_back(lo);
    return ticks;
  }
  const double raw = (hi - lo) / target;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * magnitude;
    if (step >= raw) break;
  }
  const double first = std::ceil(lo / step - 1e-9) * step;
  for (int i = 0;; ++i) {
    const double t = first + i * step;
    if (t > hi + step * 1e-9) break;
    ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
  }
  return ticks;
}

namespace {

// Layout of the plot area inside the SVG.
constexpr double kMarginLeft = 56, kMarginRight = 14, kMarginTop = 28, kMarginBottom = 42;

// Decimals that tell neighbouring ticks apart.
int TickDecimals(const std::vector<double>& ticks) {
  if (ticks.size() < 2) return 2;
  const double step = std::abs(ticks[1] - ticks[0]);
  return std::clamp(static_cast<int>(std::ceil(-std::log10(step) - 1e-9)), 0, 6);
}

}  // namespace

struct Plot::Frame {
  double x_lo = 0, x_hi = 1, y_lo = 0, y_hi = 1;
  double left = kMarginLeft, top = kMarginTop, width = 0, height = 0;

  double X(double x) const { return left + (x - x_lo) / (x_hi - x_lo) * width; }
  double Y(double y, bool down) const {
    const double t = (y - y_lo) / (y_hi - y_lo);
    return down ? top + t * height : top + (1 - t) * height;
  }
  double ScaleX(double dx) const { return dx / (x_hi - x_lo) * width; }
  double ScaleY(double dy) const { return dy / (y_hi - y_lo) * height; }
};

Plot::Plot(std::string title, std::string x_label, std::string y_label, int width_px, int height_px)
    : title_(std::move(title)),
      x_label_(std::move(x_label)),
      y_label_(std::move(y_label)),
      width_px_(width_px),
      height_px_(height_px) {}

void Plot::SetXRange(double lo, double hi) { x_range_ = {lo, hi}; }
void Plot::SetYRange(double lo, double hi) { y_range_ = {lo, hi}; }

void Plot::AddPoint(double x, double y, const std::string& colour, double radius_px, std::string tooltip) {
  Mark m;
  m.kind = MarkKind::kPoint;
  m.xy = {{x, y}};
  m.colour = colour;
  m.size = radius_px;
  m.text = std::move(tooltip);
  marks_.push_back(std::move(m));
}

void Plot::AddLine(double x0, double y0, double x1, double y1, const std::string& colour, double width_px,
                   bool dashed) {
  Mark m;
  m.kind = MarkKind::kLine;
  m.xy = {{x0, y0}, {x1, y1}};
  m.colour = colour;
  m.size = width_px;
  m.flag = dashed;
  marks_.push_back(std::move(m));
}

void Plot::AddPolyline(std::vector<std::pair<double, double>> points, const std::string& colour, double width_px,
                       bool closed) {
  Mark m;
  m.kind = MarkKind::kPolyline;
  m.xy = std::move(points);
  m.colour = colour;
  m.size = width_px;
  m.flag = closed;
  marks_.push_back(std::move(m));
}

void Plot::AddBand(std::vector<std::pair<double, double>> polygon, const std::string& fill, double opacity) {
  Mark m;
  m.kind = MarkKind::kBand;
  m.xy = std::move(polygon);
  m.colour = fill;
  m.opacity = opacity;
  marks_.push_back(std::move(m));
}

void Plot::AddBar(double x0, double x1, double y0, double y1, const std::string& fill, std::string tooltip) {
  Mark m;
  m.kind = MarkKind::kBar;
  m.xy = {{x0, y0}, {x1, y1}};
  m.colour = fill;
  m.text = std::move(tooltip);
  marks_.push_back(std::move(m));
}

void Plot::AddEllipse(double x, double y, double a, double b, double angle_deg, const std::string& colour,
                      double width_px) {
  Mark m;
  m.kind = MarkKind::kEllipse;
  m.xy = {{x, y}};
  m.colour = colour;
  m.size = width_px;
  m.a = a;
  m.b = b;
  m.angle_deg = angle_deg;
  marks_.push_back(std::move(m));
}

void Plot::AddText(double x, double y, std::string text, const std::string& colour) {
  Mark m;
  m.kind = MarkKind::kText;
  m.xy = {{x, y}};
  m.colour = colour;
  m.text = std::move(text);
  marks_.push_back(std::move(m));
}

void Plot::SetImage(std::string href, double x0, double y0, double x1, double y1) {
  image_ = Image{std::move(href), x0, y0, x1, y1};
}

void Plot::AddLegend(std::string label, const std::string& colour) { legend_.emplace_back(std::move(label), colour); }

Plot::Frame Plot::ComputeFrame() const {
  Frame f;
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo, y_lo = x_lo, y_hi = -x_lo;
  auto extend = [&](double x, double y) {
    x_lo = std::min(x_lo, x);
    x_hi = std::max(x_hi, x);
    y_lo = std::min(y_lo, y);
    y_hi = std::max(y_hi, y);
  };
  for (const Mark& m : marks_) {
    if (m.kind == MarkKind::kEllipse) {
      const double r = std::max(m.a, m.b);
      extend(m.xy[0].first - r, m.xy[0].second - r);
      extend(m.xy[0].first + r, m.xy[0].second + r);
      continue;
    }
    for (const auto& [x, y] : m.xy) extend(x, y);
  }
  if (image_) {
    extend(image_->x0, image_->y0);
    extend(image_->x1, image_->y1);
  }
  if (!std::isfinite(x_lo)) x_lo = 0, x_hi = 1, y_lo = 0, y_hi = 1;
  auto pad = [](double* lo, double* hi) {
    const double span = *hi - *lo;
    const double p = span > 0 ? 0.05 * span : (std::abs(*lo) > 0 ? 0.05 * std::abs(*lo) : 0.5);
    *lo -= p;
    *hi += p;
  };
  if (x_range_) {
    x_lo = x_range_->first, x_hi = x_range_->second;
  } else {
    pad(&x_lo, &x_hi);
  }
  if (y_range_) {
    y_lo = y_range_->first, y_hi = y_range_->second;
  } else {
    pad(&y_lo, &y_hi);
  }
  f.x_lo = x_lo, f.x_hi = x_hi, f.y_lo = y_lo, f.y_hi = y_hi;
  const double margin_left = show_axes_ ? kMarginLeft : 4, margin_bottom = show_axes_ ? kMarginBottom : 4;
  const double legend_height = legend_.empty() ? 0 : 18;
  f.left = margin_left;
  f.top = kMarginTop + legend_height;
  f.width = width_px_ - margin_left - (show_axes_ ? kMarginRight : 4);
  f.height = height_px_ - f.top - margin_bottom;
  if (equal_aspect_) {
    // Shrink one side so a data unit is as long on both axes.
    const double sx = f.width / (x_hi - x_lo), sy = f.height / (y_hi - y_lo);
    if (sx > sy) {
      f.width = sy * (x_hi - x_lo);
    } else {
      f.height = sx * (y_hi - y_lo);
    }
  }
  return f;
}

std::string Plot::Render() const {
  const Frame f = ComputeFrame();
  auto n = [](double v) { return FormatNumber(v, 2); };
  std::ostringstream out;
  out << "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"plot\" width=\"" << width_px_ << "\" height=\""
      << height_px_ << "\" viewBox=\"0 0 " << width_px_ << ' ' << height_px_ << "\" role=\"img\" aria-label=\""
      << EscapeXml(title_) << "\">\n";
  out << "<text x=\"" << n(width_px_ / 2.0) << "\" y=\"16\" text-anchor=\"middle\" class=\"title\">"
      << EscapeXml(title_) << "</text>\n";
  out << "<rect x=\"" << n(f.left) << "\" y=\"" << n(f.top) << "\" width=\"" << n(f.width) << "\" height=\""
      << n(f.height) << "\" fill=\"#fcfcfc\" stroke=\"#cccccc\"/>\n";

  if (show_axes_) {
    const std::vector<double> xt = NiceTicks(f.x_lo, f.x_hi), yt = NiceTicks(f.y_lo, f.y_hi);
    const int xd = TickDecimals(xt), yd = TickDecimals(yt);
    for (double t : xt) {
      if (!show_x_ticks_ || t < f.x_lo || t > f.x_hi) continue;
      const double x = f.X(t);
      out << "<line x1=\"" << n(x) << "\" y1=\"" << n(f.top) << "\" x2=\"" << n(x) << "\" y2=\"" << n(f.top + f.height)
          << "\" stroke=\"#eeeeee\"/>";
      out << "<text x=\"" << n(x) << "\" y=\"" << n(f.top + f.height + 14)
          << "\" text-anchor=\"middle\" class=\"tick\">" << FormatNumber(t, xd) << "</text>\n";
    }
    for (double t : yt) {
      if (!show_y_ticks_ || t < f.y_lo || t > f.y_hi) continue;
      const double y = f.Y(t, y_down_);
      out << "<line x1=\"" << n(f.left) << "\" y1=\"" << n(y) << "\" x2=\"" << n(f.left + f.width) << "\" y2=\"" << n(y)
          << "\" stroke=\"#eeeeee\"/>";
      out << "<text x=\"" << n(f.left - 4) << "\" y=\"" << n(y + 4) << "\" text-anchor=\"end\" class=\"tick\">"
          << FormatNumber(t, yd) << "</text>\n";
    }
    out << "<text x=\"" << n(f.left + f.width / 2) << "\" y=\"" << n(f.top + f.height + 32)
        << "\" text-anchor=\"middle\" class=\"axis\">" << EscapeXml(x_label_) << "</text>\n";
    out << "<text transform=\"translate(14 " << n(f.top + f.height / 2)
        << ") rotate(-90)\" text-anchor=\"middle\" class=\"axis\">" << EscapeXml(y_label_) << "</text>\n";
  }

  // A nested <svg> whose viewBox equals its place clips to the frame
  // without needing a document-unique clipPath id.
  if (clip_) {
    out << "<svg x=\"" << n(f.left) << "\" y=\"" << n(f.top) << "\" width=\"" << n(f.width) << "\" height=\""
        << n(f.height) << "\" viewBox=\"" << n(f.left) << ' ' << n(f.top) << ' ' << n(f.width) << ' ' << n(f.height)
        << "\">\n";
  }
  if (image_) {
    const double x0 = f.X(image_->x0), x1 = f.X(image_->x1);
    const double ya = f.Y(image_->y0, y_down_), yb = f.Y(image_->y1, y_down_);
    out << "<image class=\"mark\" href=\"" << EscapeXml(image_->href) << "\" x=\"" << n(std::min(x0, x1)) << "\" y=\""
        << n(std::min(ya, yb)) << "\" width=\"" << n(std::abs(x1 - x0)) << "\" height=\"" << n(std::abs(yb - ya))
        << "\" preserveAspectRatio=\"none\"/>\n";
  }

  auto points_attr = [&](const std::vector<std::pair<double, double>>& xy) {
    std::string s;
    for (size_t i = 0; i < xy.size(); ++i) {
      if (i) s += ' ';
      s += n(f.X(xy[i].first)) + "," + n(f.Y(xy[i].second, y_down_));
    }
    return s;
  };
  for (const Mark& m : marks_) {
    switch (m.kind) {
      case MarkKind::kBand:
        out << "<polygon class=\"mark\" points=\"" << points_attr(m.xy) << "\" fill=\"" << m.colour
            << "\" fill-opacity=\"" << FormatNumber(m.opacity, 3) << "\" stroke=\"none\"/>\n";
        break;
      case MarkKind::kBar: {
        const double x0 = f.X(m.xy[0].first), x1 = f.X(m.xy[1].first);
        const double y0 = f.Y(m.xy[0].second, y_down_), y1 = f.Y(m.xy[1].second, y_down_);
        out << "<rect class=\"mark\" x=\"" << n(std::min(x0, x1)) << "\" y=\"" << n(std::min(y0, y1)) << "\" width=\""
            << n(std::abs(x1 - x0)) << "\" height=\"" << n(std::abs(y1 - y0)) << "\" fill=\"" << m.colour << "\">";
        if (!m.text.empty()) out << "<title>" << EscapeXml(m.text) << "</title>";
        out << "</rect>\n";
        break;
      }
      case MarkKind::kLine:
        out << "<line class=\"mark\" x1=\"" << n(f.X(m.xy[0].first)) << "\" y1=\"" << n(f.Y(m.xy[0].second, y_down_))
            << "\" x2=\"" << n(f.X(m.xy[1].first)) << "\" y2=\"" << n(f.Y(m.xy[1].second, y_down_)) << "\" stroke=\""
            << m.colour << "\" stroke-width=\"" << n(m.size) << "\"" << (m.flag ? " stroke-dasharray=\"4 3\"" : "")
            << "/>\n";
        break;
      case MarkKind::kPolyline:
        out << '<' << (m.flag ? "polygon" : "polyline") << " class=\"mark\" points=\"" << points_attr(m.xy)
            << "\" fill=\"none\" stroke=\"" << m.colour << "\" stroke-width=\"" << n(m.size) << "\"/>\n";
        break;
      case MarkKind::kEllipse: {
        const double sx = f.ScaleX(1), sy = f.ScaleY(1);
        out << "<ellipse class=\"mark\" cx=\"0\" cy=\"0\" rx=\"" << n(m.a * sx) << "\" ry=\"" << n(m.b * sy)
            << "\" transform=\"translate(" << n(f.X(m.xy[0].first)) << ' ' << n(f.Y(m.xy[0].second, y_down_))
            << ") rotate(" << FormatNumber(m.angle_deg, 2) << ")\" fill=\"none\" stroke=\"" << m.colour
            << "\" stroke-width=\"" << n(m.size) << "\"/>\n";
        break;
      }
      case MarkKind::kText:
        out << "<text x=\"" << n(f.X(m.xy[0].first)) << "\" y=\"" << n(f.Y(m.xy[0].second, y_down_))
            << "\" class=\"note\" fill=\"" << m.colour << "\">" << EscapeXml(m.text) << "</text>\n";
        break;
      case MarkKind::kPoint:
        out << "<circle class=\"mark\" cx=\"" << n(f.X(m.xy[0].first)) << "\" cy=\"" << n(f.Y(m.xy[0].second, y_down_))
            << "\" r=\"" << n(m.size) << "\" fill=\"" << m.colour << "\" fill-opacity=\"0.8\">";
        if (!m.text.empty()) out << "<title>" << EscapeXml(m.text) << "</title>";
        out << "</circle>\n";
        break;
    }
  }

  if (clip_) out << "</svg>\n";
  double lx = f.left;
  for (const auto& [label, colour] : legend_) {
    out << "<rect x=\"" << n(lx) << "\" y=\"" << n(kMarginTop - 4) << "\" width=\"10\" height=\"10\" fill=\"" << colour
        << "\"/><text x=\"" << n(lx + 14) << "\" y=\"" << n(kMarginTop + 5) << "\" class=\"legend\">"
        << EscapeXml(label) << "</text>\n";
    lx += 24 + 6.5 * static_cast<double>(label.size());
  }
  out << "</svg>\n";
  return out.str();
}

std::string Histogram(const std::string& title, const std::string& x_label, const std::vector<double>& values,
                      int num_bins, double lo, double hi, const std::string& colour) {
  SEEREACH_CHECK(num_bins >= 1 && hi > lo, "histogram: bad bins or range");
  std::vector<int> counts(static_cast<size_t>(num_bins), 0);
  const double width = (hi - lo) / num_bins;
  for (double v : values) {
    const int b = std::clamp(static_cast<int>(std::floor((v - lo) / width)), 0, num_bins - 1);
    ++counts[static_cast<size_t>(b)];
  }
  Plot plot(title, x_label, "count");
  plot.SetXRange(lo, hi);
  const int max_count = counts.empty() ? 0 : *std::max_element(counts.begin(), counts.end());
  plot.SetYRange(0, std::max(1.0, max_count * 1.08));
  for (int b = 0; b < num_bins; ++b) {
    const int c = counts[static_cast<size_t>(b)];
    if (c == 0) continue;
    const double x0 = lo + b * width, x1 = x0 + width;
    plot.AddBar(x0, x1, 0, c, colour,
                "[" + FormatNumber(x0, 4) + ", " + FormatNumber(x1, 4) + "): " + std::to_string(c));
  }
  return plot.Render();
}

std::string BarChart(const std::string& title, const std::string& y_label, const std::vector<std::string>& labels,
                     const std::vector<double>& values, const std::vector<std::string>& colours) {
  SEEREACH_CHECK(labels.size() == values.size() && labels.size() == colours.size(), "bar chart: size mismatch");
  Plot plot(title, "", y_label);
  plot.SetShowXTicks(false);
  const double n = static_cast<double>(labels.size());
  plot.SetXRange(0, std::max(1.0, n));
  double max_value = 0;
  for (double v : values) max_value = std::max(max_value, v);
  plot.SetYRange(0, max_value > 0 ? max_value * 1.15 : 1);
  for (size_t i = 0; i < labels.size(); ++i) {
    const double x = static_cast<double>(i);
    plot.AddBar(x + 0.15, x + 0.85, 0, values[i], colours[i], labels[i] + ": " + FormatNumber(values[i], 4));
    plot.AddText(x + 0.2, values[i] + max_value * 0.03, labels[i] + " " + FormatNumber(values[i], 3));
  }
  return plot.Render();
}

std::string ReliabilityDiagram(const std::string& title, const std::vector<ReliabilitySeries>& series) {
  Plot plot(title, "mean predicted probability", "observed frequency", 340, 320);
  plot.SetXRange(0, 1);
  plot.SetYRange(0, 1);
  plot.SetEqualAspect(true);
  plot.AddLine(0, 0, 1, 1, "#888888", 1, true);
  int max_count = 1;
  for (const ReliabilitySeries& s : series) {
    for (int c : s.counts) max_count = std::max(max_count, c);
  }
  for (const ReliabilitySeries& s : series) {
    plot.AddLegend(s.label, s.colour);
    std::vector<std::pair<double, double>> line;
    for (size_t i = 0; i < s.mean_predicted.size(); ++i) {
      line.emplace_back(s.mean_predicted[i], s.observed_frequency[i]);
      const double radius = 2.0 + 5.0 * std::sqrt(static_cast<double>(s.counts[i]) / max_count);
      plot.AddPoint(s.mean_predicted[i], s.observed_frequency[i], s.colour, radius,
                    s.label + ": predicted " + FormatNumber(s.mean_predicted[i], 3) + ", observed " +
                        FormatNumber(s.observed_frequency[i], 3) + ", n = " + std::to_string(s.counts[i]));
    }
    if (line.size() >= 2) plot.AddPolyline(std::move(line), s.colour, 1);
  }
  return plot.Render();
}

}  // namespace seereach::svg
