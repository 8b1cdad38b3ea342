// `seereach dataset show`: one demo as PNG frames and an HTML page, and the
// replay that re-renders a stored observation from the simulator
// (dataset/dataset.h).

#include <cmath>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/image_io.h"
#include "dataset/dataset.h"
#include "dataset/dataset_io.h"

namespace fs = std::filesystem;

namespace seereach::dataset {
namespace {

std::string Num(float v) { return std::isfinite(v) ? fmt::format("{:.3f}", v) : "–"; }

// A small SVG line plot of several series over slow ticks.
std::string Plot(const std::vector<std::pair<std::string, std::vector<float>>>& series, const char* title) {
  const int w = 640, h = 160, pad = 30;
  float lo = 0.0f, hi = 1.0f;
  size_t n = 1;
  for (const auto& [name, v] : series) {
    n = std::max(n, v.size());
    for (float x : v) {
      if (!std::isfinite(x)) continue;
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
  }
  const char* colours[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"};
  std::string svg = fmt::format("<h3>{}</h3><svg width='{}' height='{}' style='background:#fafafa'>", title, w, h);
  for (size_t s = 0; s < series.size(); ++s) {
    std::string points;
    const auto& v = series[s].second;
    for (size_t i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v[i])) continue;
      const double x = pad + (w - 2 * pad) * (n > 1 ? static_cast<double>(i) / (n - 1) : 0.0);
      const double y = h - pad - (h - 2 * pad) * (v[i] - lo) / std::max(hi - lo, 1e-6f);
      points += fmt::format("{:.1f},{:.1f} ", x, y);
    }
    svg += fmt::format("<polyline fill='none' stroke='{}' stroke-width='1.5' points='{}'/>", colours[s % 6], points);
    svg += fmt::format("<text x='{}' y='{}' font-size='11' fill='{}'>{}</text>", pad + 110 * s, 14, colours[s % 6],
                       series[s].first);
  }
  svg += fmt::format("<text x='2' y='{}' font-size='10'>{:.2f}</text><text x='2' y='{}' font-size='10'>{:.2f}</text>",
                     pad, hi, h - pad, lo);
  return svg + "</svg>";
}

}  // namespace

void ShowDemo(const fs::path& file, int64_t episode_id, const fs::path& out_dir) {
  const DemoRecord d = ReadDemo(file, episode_id);
  const Json meta = ReadDatasetMeta(file);
  const int chunk = meta.at("config").at("action_chunk").get<int>();
  const std::vector<std::string> option_names = meta.at("option_names").get<std::vector<std::string>>();
  AtomicDirectory out(out_dir, /*replace=*/true);
  fs::create_directories(out.staging() / "frames");
  const int t = d.num_slow(), h = d.height, w = d.width;
  for (int j = 0; j < t; ++j) {
    cv::Mat rgb(h, w, CV_8UC3, const_cast<uint8_t*>(&d.rgb[static_cast<size_t>(j) * h * w * 3]));
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    WriteImageAtomic(out.staging() / "frames" / fmt::format("rgb_{:04d}.png", j), bgr);
    cv::Mat depth(h, w, CV_16UC1, const_cast<uint16_t*>(&d.depth_mm[static_cast<size_t>(j) * h * w]));
    WriteImageAtomic(out.staging() / "frames" / fmt::format("depth_mm_{:04d}.png", j), depth.clone());
    // A viewable depth picture: 0..1.5 m to 255..0, holes black.
    cv::Mat view(h, w, CV_8UC1);
    for (int i = 0; i < h * w; ++i) {
      const uint16_t z = d.depth_mm[static_cast<size_t>(j) * h * w + i];
      view.data[i] = z == 0 ? 0 : static_cast<uint8_t>(255 - std::min(255, z * 255 / 1500));
    }
    WriteImageAtomic(out.staging() / "frames" / fmt::format("depth_view_{:04d}.png", j), view);
  }
  std::vector<float> helps, hurts, ambiguous, gate, dm, dstar, fwd, ext;
  for (int j = 0; j < t; ++j) {
    helps.push_back(d.sign_target[3 * j]);
    hurts.push_back(d.sign_target[3 * j + 1]);
    ambiguous.push_back(d.sign_target[3 * j + 2]);
    gate.push_back(d.gate_target[j]);
    dm.push_back(d.d_m[j]);
    dstar.push_back(d.d_star_m[j]);
    fwd.push_back(d.actions[static_cast<size_t>(j) * chunk * kCommandSize + 0]);
    ext.push_back(d.actions[static_cast<size_t>(j) * chunk * kCommandSize + 3]);
  }
  std::string html = fmt::format(
      "<!doctype html><html><head><meta charset='utf-8'><title>demo_{0}</title>"
      "<style>body{{font-family:sans-serif}} td,th{{padding:2px 6px;font-size:12px}} img{{image-rendering:pixelated}}"
      "</style></head><body><h1>demo_{0}</h1><p>{1}: cultivar {2}, scene {3}, bunch {4}, start {5}, split {6}; "
      "instruction \"{7}\"; result {8} in {9:.1f} s; {10} slow ticks, {11} fast ticks.</p>",
      episode_id, file.filename().string(), d.cultivar, d.scene_seed, d.target_bunch, d.start_kind, d.split,
      d.instruction, d.result, d.cycle_time_s, t, d.num_fast());
  if (d.rollout) {
    int differ = 0;
    for (int f = 0; f < d.num_fast(); ++f) differ += d.executed_option[f] != d.fast_option[f];
    html += fmt::format(
        "<p>A rollout episode: the model drove (its result above), the replanning expert labelled. The model ran "
        "another option than the expert's at {} of {} fast ticks; the option column is the expert's, the "
        "next the model's.</p>",
        differ, d.num_fast());
  }
  html += Plot({{"helps", helps}, {"hurts", hurts}, {"ambiguous", ambiguous}, {"gate E[s]", gate}}, "Sign targets");
  html += Plot({{"d (m)", dm}, {"d* (m)", dstar}}, "Distance to the target and d*");
  html += Plot({{"base forward (m/s)", fwd}, {"arm extension (m/s)", ext}}, "Commands at the slow ticks");
  html +=
      "<table><tr><th>tick</th><th>t (s)</th><th>rgb</th><th>depth</th><th>target (helps, hurts, ambiguous)</th>"
      "<th>E[s]</th><th>d (m)</th><th>d* (m)</th><th>in band</th><th>regime</th><th>option</th>";
  html += d.rollout ? "<th>model ran</th></tr>" : "</tr>";
  for (int j = 0; j < t; ++j) {
    const int opt = d.option[j];
    html += fmt::format(
        "<tr><td>{0}</td><td>{1:.1f}</td><td><img src='frames/rgb_{0:04d}.png' width='{2}'></td>"
        "<td><img src='frames/depth_view_{0:04d}.png' width='{2}'></td><td>({3:.2f}, {4:.2f}, {5:.2f})</td>"
        "<td>{6:+.2f}</td><td>{7}</td><td>{8}</td><td>{9}</td><td>{10}</td><td>{11}</td>",
        j, d.slow_t_s[j], std::max(96, w), d.sign_target[3 * j], d.sign_target[3 * j + 1], d.sign_target[3 * j + 2],
        d.gate_target[j], Num(d.d_m[j]), Num(d.d_star_m[j]), d.in_band[j] ? "yes" : "no",
        ViewRegimeName(static_cast<ViewRegime>(d.regime[j])),
        opt >= 0 && opt < static_cast<int>(option_names.size()) ? option_names[opt] : "–");
    if (d.rollout) {
      const int f = d.slow_fast_index[j];
      const int ran = f < d.num_fast() ? d.executed_option[f] : -1;
      html +=
          fmt::format("<td>{}</td>", ran >= 0 && ran < static_cast<int>(option_names.size()) ? option_names[ran] : "–");
    }
    html += "</tr>";
  }
  html += "</table></body></html>\n";
  AtomicWriteFile(out.staging() / "index.html", html);
  out.Commit();
}

sim::Observation ReplayObservation(const fs::path& file, int64_t episode_id, int slow_index) {
  const DemoRecord d = ReadDemo(file, episode_id);
  const Json meta = ReadDatasetMeta(file);
  if (slow_index < 0 || slow_index >= d.num_slow()) {
    throw InputError(
        Issue{file.string(), fmt::format("demo_{}", episode_id), "", fmt::format("no slow tick {}", slow_index)});
  }
  const DatasetConfig c = DatasetConfigFromJson(meta.at("config"), file.string() + " /meta config", {});
  sim::SceneOptions so;
  so.num_bunches = c.bunches_per_scene;
  so.seed = d.scene_seed;
  const sim::HarvestWorld world(sim::LoadCultivar(d.cultivar), so);
  sim::EpisodeSpec spec;
  spec.episode_id = d.episode_id;
  spec.scene_seed = d.scene_seed;
  spec.target_bunch = d.target_bunch;
  spec.seed = d.episode_seed;
  spec.start.camera_centre_world =
      Eigen::Vector3d(d.start_camera_centre_m[0], d.start_camera_centre_m[1], d.start_camera_centre_m[2]);
  spec.start.extension_m = d.start_extension_m;
  spec.start.heading_offset_rad = d.start_heading_offset_rad;
  sim::HarvestEpisodeSim s(world, spec, c.harvest);
  const int target_tick = d.slow_fast_index[slow_index];
  const int fast_ticks = static_cast<int>(d.fast_option.size());
  sim::Action executed;
  for (int f = 0; f < target_tick; ++f) {
    // A rollout episode ran the model's actions, stored beside the labels.
    const std::vector<int8_t>& option = d.rollout ? d.executed_option : d.fast_option;
    const std::vector<double>& command = d.rollout ? d.executed_command : d.fast_command;
    sim::Action a;
    a.option_probabilities[option[f]] = 1.0;
    for (int k = 0; k < 3; ++k) {
      a.base_command[k] = command[f * kCommandSize + k];
      a.arm_command[k] = command[f * kCommandSize + 3 + k];
    }
    // A delayed switch (expert_switch_delay_probability) ran the previous
    // tick's action instead: the next tick's running option says so.
    const bool delayed = !d.rollout && f > 0 && f + 1 < fast_ticks &&
                         static_cast<int>(d.fast_proprio[(f + 1) * kProprioSize + 11]) != d.fast_option[f];
    if (delayed) a = executed;
    sim::HarvestEpisodeSim::TickRecord rec;
    s.Step(a, &rec);
    executed = a;
  }
  return s.Observe(slow_index);
}

}  // namespace seereach::dataset
