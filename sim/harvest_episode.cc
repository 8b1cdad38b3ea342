// The episode loop (two-rate callbacks, latency charging) and one
// episode's log (sim/harvest.h, docs/harvest.md "Episode log").

#include <chrono>
#include <cmath>
#include <deque>

#include "core/rng.h"
#include "sim/harvest.h"

namespace seereach::sim {
namespace {

constexpr uint64_t kPolicySeedTag = 0x504f;

Json Vec3(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }

Json StateJson(const RobotState& s) {
  return Json{{"base_x_m", s.base_x_m},           {"base_y_m", s.base_y_m},
              {"heading_rad", s.heading_rad},     {"arm_extension_m", s.extension_m},
              {"wrist_yaw_rad", s.wrist_yaw_rad}, {"wrist_pitch_rad", s.wrist_pitch_rad}};
}

Json SignJson(const ApproachSignResult& s) {
  return Json{{"s_phys", s.sign},
              {"d_m", s.d_m},
              {"visible_fraction", s.visible_fraction_now},
              {"closest_admissible_m", s.closest_admissible_m},
              {"stopped_by_obstacle", s.stopped_by_obstacle},
              {"clear_distance_m", s.clear_distance_m ? Json(*s.clear_distance_m) : Json(nullptr)},
              {"hidden_distance_m", s.hidden_distance_m ? Json(*s.hidden_distance_m) : Json(nullptr)}};
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

EpisodeLog RunEpisode(const HarvestWorld& world, const EpisodeSpec& spec, const HarvestOptions& o,
                      HarvestPolicy* policy, const std::string& cultivar_name) {
  HarvestEpisodeSim sim(world, spec, o);
  EpisodeLog log;
  log.spec = spec;
  log.cultivar = cultivar_name;
  log.policy = policy->Name();
  log.target_bunch_instance_id = world.scene().bunches[spec.target_bunch].instance_id;
  log.instruction = sim.Instruction();
  log.start = sim.Classify();
  log.start_state = sim.state();
  log.target_world = sim.target_world();
  log.tick_s = o.tick_s();

  policy->BeginEpisode(EpisodeContext{spec.episode_id, MixSeed(spec.seed, kPolicySeedTag), o.tick_s()});
  const double slow_period = 1.0 / o.slow_hz;
  struct Pending {
    SlowResult result;
    double ready_s;
  };
  std::deque<Pending> pending;
  SlowResult cached;
  double next_slow_s = 0.0;
  double slow_busy_until_s = 0.0;
  int slow_index = 0;
  struct PendingAction {
    Action action;
    double apply_s;
  };
  std::deque<PendingAction> actions;
  Action applied;
  applied.option_probabilities[static_cast<int>(HarvestOption::kPause)] = 1.0;
  double fast_latency_sum = 0.0;
  int fast_calls = 0;
  while (!sim.ended()) {
    const double t = sim.time_s();
    // The slow branch: one call at a time; a call that runs past its period
    // delays the next one.
    if (t + 1e-9 >= next_slow_s && t + 1e-9 >= slow_busy_until_s) {
      const Observation obs = sim.Observe(slow_index);
      SlowTickRecord rec;
      rec.t_s = t;
      rec.sign = sim.PhysicalSign();
      rec.d_m = rec.sign.d_m;
      // The privileged call is part of the slow branch's work (the expert
      // plans there), so its time is charged with it.
      const auto t0 = std::chrono::steady_clock::now();
      if (policy->WantsPrivileged()) {
        const HarvestLookahead lookahead(sim);
        policy->Privileged(PrivilegedInfo{rec.sign.sign, rec.sign.visible_fraction_now, &lookahead});
      }
      SlowResult result = policy->Slow(obs);
      const double measured = Seconds(t0);
      double latency = 0.0;
      if (o.slow_latency_ms) {
        latency = *o.slow_latency_ms * 1e-3;
      } else if (o.charge_latency) {
        latency = measured;
      }
      result.valid = true;
      result.observation_time_s = t;
      pending.push_back(Pending{std::move(result), t + latency});
      slow_busy_until_s = t + latency;
      while (next_slow_s <= t + 1e-9) next_slow_s += slow_period;
      rec.latency_s = latency;
      rec.result_ready_s = t + latency;
      log.slow_ticks.push_back(rec);
      ++slow_index;
    }
    while (!pending.empty() && pending.front().ready_s <= t + 1e-9) {
      cached = std::move(pending.front().result);
      pending.pop_front();
    }
    // The fast branch: its action takes effect once computed.
    const auto t0 = std::chrono::steady_clock::now();
    Action action = policy->Fast(cached, sim.Proprio());
    const double measured = Seconds(t0);
    double latency = 0.0;
    if (o.fast_latency_ms) {
      latency = *o.fast_latency_ms * 1e-3;
    } else if (o.charge_latency) {
      latency = measured;
    }
    fast_latency_sum += latency;
    ++fast_calls;
    // A fast call shorter than a tick acts in its own tick, as a control
    // loop that meets its period does; a longer one acts whole ticks later.
    const double delay = std::floor(latency / o.tick_s() + 1e-9) * o.tick_s();
    actions.push_back(PendingAction{action, t + delay});
    while (!actions.empty() && actions.front().apply_s <= t + 1e-9) {
      applied = actions.front().action;
      actions.pop_front();
    }
    HarvestEpisodeSim::TickRecord rec;
    sim.Step(applied, &rec);
    log.ticks.push_back(rec);
  }
  log.outcome = sim.outcome();
  log.fast_latency_s = fast_calls ? fast_latency_sum / fast_calls : 0.0;
  return log;
}

Json EpisodeLogToJson(const EpisodeLog& log) {
  Json ticks = Json::array();
  const EpisodeOutcome& out = log.outcome;
  for (size_t i = 0; i < log.ticks.size(); ++i) {
    const auto& t = log.ticks[i];
    // Reward terms (docs/harvest.md): time spent, pushing against an
    // obstacle, and on the last tick the harvest and the berry damage.
    const bool last = i + 1 == log.ticks.size();
    Json reward{{"time", -log.tick_s},
                {"contact", t.contact ? -1.0 : 0.0},
                {"harvest", last && out.success ? 1.0 : 0.0},
                {"damage", last ? -out.berry_loss_fraction : 0.0}};
    ticks.push_back(Json{{"t_s", t.t_s},
                         {"option", HarvestOptionName(t.option)},
                         {"option_probabilities", t.action.option_probabilities},
                         {"base_command", t.action.base_command},
                         {"arm_command", t.action.arm_command},
                         {"restoring", t.restoring},
                         {"contact", t.contact},
                         {"state", StateJson(t.state)},
                         {"camera_m", Vec3(t.camera_world)},
                         {"reward", reward}});
  }
  Json slow = Json::array();
  for (const auto& s : log.slow_ticks) {
    Json j = SignJson(s.sign);
    j["t_s"] = s.t_s;
    j["latency_s"] = s.latency_s;
    j["result_ready_s"] = s.result_ready_s;
    slow.push_back(j);
  }
  Json start = SignJson(log.start.sign);
  start["d_m"] = log.start.d_m;
  start["d_star_m"] = log.start.d_star_m ? Json(*log.start.d_star_m) : Json(nullptr);
  start["in_band"] = log.start.in_band;
  start["camera_centre_m"] = Vec3(log.spec.start.camera_centre_world);
  start["state"] = StateJson(log.start_state);
  start["plan_sample_id"] = log.spec.start.plan_sample_id ? Json(*log.spec.start.plan_sample_id) : Json(nullptr);
  return Json{{"format", "seereach.harvest_episode"},
              {"format_version", 1},
              {"episode_id", log.spec.episode_id},
              {"cultivar", log.cultivar},
              {"scene_seed", log.spec.scene_seed},
              {"target_bunch_id", log.spec.target_bunch},
              {"target_bunch_instance_id", log.target_bunch_instance_id},
              {"target_m", Vec3(log.target_world)},
              {"seed", log.spec.seed},
              {"policy", log.policy},
              {"instruction", log.instruction},
              {"instruction_tokens", TokenizeInstruction(log.instruction)},
              {"start", start},
              {"outcome", Json{{"result", EpisodeResultName(out.result)},
                               {"success", out.success},
                               {"undamaged", out.undamaged},
                               {"berries_lost", out.berries_lost},
                               {"berry_loss_fraction", out.berry_loss_fraction},
                               {"cycle_time_s", out.cycle_time_s},
                               {"num_options", out.num_options},
                               {"num_ticks", out.num_ticks},
                               {"cut_visible_fraction", out.cut_visible_fraction},
                               {"cut_distance_m", out.cut_distance_m},
                               {"mean_fast_latency_s", log.fast_latency_s}}},
              {"ticks", ticks},
              {"slow_ticks", slow}};
}

}  // namespace seereach::sim
