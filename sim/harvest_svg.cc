// One episode as a picture: a top view (x along the row, y away from it) of
// the camera and base paths among the leaves near the target, and the
// slow ticks' visible fraction, camera distance and s_phys over time.

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "sim/harvest.h"

namespace seereach::sim {
namespace {

constexpr double kPanel = 420.0;  // px, each panel
constexpr double kMargin = 40.0;

const char* SignColour(int s) { return s > 0 ? "#1a9850" : (s < 0 ? "#d73027" : "#4575b4"); }

}  // namespace

std::string EpisodeSvg(const EpisodeLog& log, const HarvestWorld& world, const HarvestOptions& options) {
  const Eigen::Vector3d target = log.target_world;
  // Top view window: 1.6 m along the row centred on the target, from
  // behind the row plane to past the farthest base position.
  double y_max = 0.6;
  for (const auto& t : log.ticks) y_max = std::max({y_max, t.state.base_y_m + 0.1, t.camera_world.y() + 0.1});
  y_max = std::max(y_max, log.start_state.base_y_m + 0.1);
  const double x_min = target.x() - 0.8, x_max = target.x() + 0.8, y_min = -0.3;
  const double scale = kPanel / std::max(x_max - x_min, y_max - y_min);
  auto px = [&](double x) { return kMargin + (x - x_min) * scale; };
  auto py = [&](double y) { return kMargin + (y_max - y) * scale; };

  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0f}\" height=\"{:.0f}\" font-family=\"sans-serif\" "
      "font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
      3 * kMargin + 2 * kPanel, 2 * kMargin + kPanel + 40);
  svg += fmt::format(
      "<text x=\"{:.0f}\" y=\"18\" font-size=\"13\">episode {} · {} · {} · start s_phys {:+d}, d {:.2f} m{} · "
      "{} at {:.1f} s</text>\n",
      kMargin, log.spec.episode_id, log.policy, log.instruction, log.start.s_phys, log.start.d_m,
      log.start.d_star_m ? fmt::format(", d* {:.2f} m", *log.start.d_star_m) : std::string(),
      EpisodeResultName(log.outcome.result), log.outcome.cycle_time_s);
  svg += fmt::format(
      "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"none\" stroke=\"#999\"/>\n", kMargin,
      kMargin, (x_max - x_min) * scale, (y_max - y_min) * scale);
  svg += fmt::format(
      "<clipPath id=\"top\"><rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\"/></clipPath>\n"
      "<g clip-path=\"url(#top)\">\n",
      kMargin, kMargin, (x_max - x_min) * scale, (y_max - y_min) * scale);
  svg += fmt::format(
      "<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#8c6d31\" stroke-dasharray=\"4 3\"/>\n",
      px(x_min), py(0.0), px(x_max), py(0.0));
  // Leaves near the target: their rims seen from above.
  for (const Leaf& leaf : world.scene().leaves) {
    if (std::abs(leaf.centre_world.x() - target.x()) > 0.8 + leaf.radius_m) continue;
    if (std::abs(leaf.centre_world.z() - target.z()) > 0.4) continue;
    Eigen::Vector3d a = leaf.normal_world.cross(Eigen::Vector3d::UnitZ());
    if (a.norm() < 1e-6) a = Eigen::Vector3d::UnitX();
    a.normalize();
    const Eigen::Vector3d b = leaf.normal_world.cross(a).normalized();
    std::string points;
    for (int k = 0; k < 24; ++k) {
      const double phi = 2.0 * M_PI * k / 24;
      const Eigen::Vector3d p = leaf.centre_world + leaf.radius_m * (std::cos(phi) * a + std::sin(phi) * b);
      points += fmt::format("{:.1f},{:.1f} ", px(p.x()), py(p.y()));
    }
    svg += fmt::format("<polygon points=\"{}\" fill=\"{}\" fill-opacity=\"0.35\" stroke=\"#3a7d2c\"/>\n", points,
                       leaf.bunch_id && *leaf.bunch_id == log.spec.target_bunch ? "#4daf4a" : "#a6d96a");
  }
  std::string cam_path, base_path;
  cam_path += fmt::format("{:.1f},{:.1f} ", px(log.spec.start.camera_centre_world.x()),
                          py(log.spec.start.camera_centre_world.y()));
  base_path += fmt::format("{:.1f},{:.1f} ", px(log.start_state.base_x_m), py(log.start_state.base_y_m));
  for (const auto& t : log.ticks) {
    cam_path += fmt::format("{:.1f},{:.1f} ", px(t.camera_world.x()), py(t.camera_world.y()));
    base_path += fmt::format("{:.1f},{:.1f} ", px(t.state.base_x_m), py(t.state.base_y_m));
  }
  svg += fmt::format("<polyline points=\"{}\" fill=\"none\" stroke=\"#777\" stroke-width=\"2\"/>\n", base_path);
  svg += fmt::format("<polyline points=\"{}\" fill=\"none\" stroke=\"#2166ac\" stroke-width=\"2\"/>\n", cam_path);
  for (const auto& t : log.ticks) {
    if (t.contact) {
      svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"3\" fill=\"#f46d43\"/>\n", px(t.camera_world.x()),
                         py(t.camera_world.y()));
    }
  }
  svg +=
      fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"4\" fill=\"#b2182b\"/>\n", px(target.x()), py(target.y()));
  const RobotState& base_end = log.ticks.empty() ? log.start_state : log.ticks.back().state;
  svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"5\" fill=\"none\" stroke=\"#777\" stroke-width=\"2\"/>\n",
                     px(log.start_state.base_x_m), py(log.start_state.base_y_m));
  svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"3\" fill=\"#777\"/>\n", px(base_end.base_x_m),
                     py(base_end.base_y_m));
  svg += "</g>\n";
  svg += fmt::format(
      "<text x=\"{:.0f}\" y=\"{:.0f}\">top view (x along the row, y away from it): camera path (blue),</text>\n"
      "<text x=\"{:.0f}\" y=\"{:.0f}\">base start (ring) and path (grey), contacts (orange), cut point (red), leaves "
      "(green)</text>\n",
      kMargin, 2 * kMargin + kPanel + 10, kMargin, 2 * kMargin + kPanel + 25);

  // Right panel: slow ticks over time.
  const double x0 = 2 * kMargin + kPanel, y0 = kMargin;
  const double t_end = std::max(1.0, log.outcome.cycle_time_s);
  double d_top = 0.3;
  for (const auto& s : log.slow_ticks) d_top = std::max(d_top, s.d_m);
  auto tx = [&](double t) { return x0 + t / t_end * kPanel; };
  svg += fmt::format(
      "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"none\" stroke=\"#999\"/>\n", x0, y0,
      kPanel, kPanel);
  const double vmin_y = y0 + (1.0 - options.visible_fraction_min) * kPanel;
  svg += fmt::format(
      "<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#bbb\" stroke-dasharray=\"3 3\"/>\n", x0,
      vmin_y, x0 + kPanel, vmin_y);
  std::string vis, dist;
  for (const auto& s : log.slow_ticks) {
    const double x = tx(s.t_s);
    const double vy = y0 + (1.0 - s.sign.visible_fraction_now) * kPanel;
    vis += fmt::format("{:.1f},{:.1f} ", x, vy);
    dist += fmt::format("{:.1f},{:.1f} ", x, y0 + (1.0 - s.d_m / d_top) * kPanel);
    svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"4\" fill=\"{}\"/>\n", x, vy, SignColour(s.sign.sign));
  }
  svg += fmt::format("<polyline points=\"{}\" fill=\"none\" stroke=\"#333\"/>\n", vis);
  svg += fmt::format("<polyline points=\"{}\" fill=\"none\" stroke=\"#2166ac\" stroke-dasharray=\"5 3\"/>\n", dist);
  svg += fmt::format(
      "<text x=\"{:.0f}\" y=\"{:.0f}\">slow ticks over 0–{:.1f} s: visible fraction 0–1 (black; v_min dotted;</text>\n"
      "<text x=\"{:.0f}\" y=\"{:.0f}\">dots s_phys +1 green, −1 red, 0 blue), camera distance 0–{:.2f} m (blue "
      "dashed)</text>\n",
      x0, 2 * kMargin + kPanel + 10, t_end, x0, 2 * kMargin + kPanel + 25, d_top);
  svg += "</svg>\n";
  return svg;
}

}  // namespace seereach::sim
