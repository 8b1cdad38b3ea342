// Plans, the plan follower, the expert's search and the reference policies
// (sim/harvest.h, docs/harvest.md "Expert" and "Reference policies").

#include <algorithm>
#include <cmath>
#include <numeric>

#include <fmt/format.h>

#include "core/rng.h"
#include "sim/harvest.h"

namespace seereach::sim {
namespace {

constexpr double kGoalTolerance = 1e-4;
// A motion counts as stalled after this many ticks without progress.
constexpr int kStallTicks = 2;
constexpr uint64_t kRandomPolicyTag = 0x5250;

Action OneHot(HarvestOption option) {
  Action a;
  a.option_probabilities[static_cast<int>(option)] = 1.0;
  return a;
}

bool SamePlan(const std::vector<PlanStep>& a, const std::vector<PlanStep>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].option != b[i].option || a[i].goal != b[i].goal || a[i].goal2 != b[i].goal2 ||
        a[i].lean_first != b[i].lean_first) {
      return false;
    }
  }
  return true;
}

bool IsViewpointChange(HarvestOption o) {
  return o == HarvestOption::kReposition || o == HarvestOption::kReconfigureWrist || o == HarvestOption::kBackOff;
}

}  // namespace

std::string PlanToString(const std::vector<PlanStep>& plan) {
  std::string s;
  for (const PlanStep& step : plan) {
    if (!s.empty()) s += " > ";
    s += HarvestOptionName(step.option);
    switch (step.option) {
      case HarvestOption::kApproach:
      case HarvestOption::kLeanIn:
      case HarvestOption::kBackOff:
        s += fmt::format("(d={:.3f}{})", step.goal, step.lean_first ? ",lean first" : "");
        break;
      case HarvestOption::kReposition: s += fmt::format("(x={:.3f})", step.goal); break;
      case HarvestOption::kReconfigureWrist:
        s += fmt::format("(yaw={:.3f},pitch={:.3f})", step.goal, step.goal2);
        break;
      case HarvestOption::kPause: s += fmt::format("({:.1f}s)", step.goal); break;
      default: break;
    }
  }
  return s;
}

PlanFollower::PlanFollower(std::vector<PlanStep> plan, const HarvestOptions& options)
    : plan_(std::move(plan)), o_(options) {}

Action PlanFollower::Next(const Proprioception& p) {
  const double dt = o_.tick_s();
  // Progress since the last call, judged on the option this follower chose
  // then and the simulator ran unrestored.
  const bool judged = last_ && !last_->restoring && p.current_option == last_->current_option;
  while (!done()) {
    const PlanStep& step = plan_[index_];
    auto advance = [&] {
      ++index_;
      base_stalled_ = false;
      stall_ticks_ = 0;
      last_.reset();
    };
    auto stalled = [&](double progress) {
      if (!judged) return false;
      stall_ticks_ = progress < 1e-7 ? stall_ticks_ + 1 : 0;
      return stall_ticks_ >= kStallTicks;
    };
    Action a;
    switch (step.option) {
      case HarvestOption::kApproach:
      case HarvestOption::kLeanIn: {
        const double rem = p.camera_to_target_estimate_m - step.goal;
        if (rem <= kGoalTolerance) {
          advance();
          continue;
        }
        if (last_ && stalled(last_->camera_to_target_estimate_m - p.camera_to_target_estimate_m)) {
          if (base_stalled_) {  // both motions are blocked: the step is as done as it gets
            advance();
            continue;
          }
          base_stalled_ = true;  // switch to the other motion
          stall_ticks_ = 0;
        }
        const bool lean_primary = step.lean_first || step.option == HarvestOption::kLeanIn;
        const bool lean = lean_primary != base_stalled_;
        a = OneHot(lean ? HarvestOption::kLeanIn : HarvestOption::kApproach);
        if (lean) {
          a.arm_command[0] = std::min(o_.lean_speed_mps, rem / dt);
        } else {
          a.base_command[0] = std::min(o_.approach_speed_mps, rem / dt);
        }
        break;
      }
      case HarvestOption::kBackOff: {
        const double rem = step.goal - p.camera_to_target_estimate_m;
        if (rem <= kGoalTolerance ||
            (last_ && stalled(p.camera_to_target_estimate_m - last_->camera_to_target_estimate_m))) {
          advance();
          continue;
        }
        a = OneHot(HarvestOption::kBackOff);
        a.base_command[0] = -std::min(o_.backoff_speed_mps, rem / dt);
        break;
      }
      case HarvestOption::kReposition: {
        const double rem = step.goal - p.base_x_m;
        if (std::abs(rem) <= kGoalTolerance || (last_ && stalled(std::abs(p.base_x_m - last_->base_x_m)))) {
          advance();
          continue;
        }
        a = OneHot(HarvestOption::kReposition);
        a.base_command[1] = std::clamp(rem / dt, -o_.lateral_speed_mps, o_.lateral_speed_mps);
        break;
      }
      case HarvestOption::kReconfigureWrist: {
        const double ry = step.goal - p.wrist_yaw_rad, rp = step.goal2 - p.wrist_pitch_rad;
        if ((std::abs(ry) <= kGoalTolerance && std::abs(rp) <= kGoalTolerance) ||
            (last_ && stalled(std::abs(p.wrist_yaw_rad - last_->wrist_yaw_rad) +
                              std::abs(p.wrist_pitch_rad - last_->wrist_pitch_rad)))) {
          advance();
          continue;
        }
        a = OneHot(HarvestOption::kReconfigureWrist);
        a.arm_command[1] = std::clamp(ry / dt, -o_.wrist_rate_max_radps, o_.wrist_rate_max_radps);
        a.arm_command[2] = std::clamp(rp / dt, -o_.wrist_rate_max_radps, o_.wrist_rate_max_radps);
        break;
      }
      case HarvestOption::kPause: {
        if (!last_) pause_start_s_ = p.time_s;
        if (p.time_s - pause_start_s_ >= step.goal - 1e-9) {
          advance();
          continue;
        }
        a = OneHot(HarvestOption::kPause);
        break;
      }
      case HarvestOption::kSkip:
      case HarvestOption::kCut: a = OneHot(step.option); break;
    }
    Proprioception snapshot = p;
    // Remember which option this call chose, so the next call can judge it.
    const int chosen = static_cast<int>(ChosenOption(a));
    snapshot.current_option = chosen;
    snapshot.restoring = p.current_option != chosen || p.restoring;
    last_ = snapshot;
    return a;
  }
  return OneHot(HarvestOption::kPause);
}

std::vector<PlanStep> AlwaysApproachPlan(const HarvestOptions& options) {
  return {PlanStep{HarvestOption::kApproach, options.closest_reach_m, 0.0, false}, PlanStep{HarvestOption::kCut}};
}

ExpertPlan PlanExpert(const HarvestLookahead& lookahead, const HarvestOptions& o, double delay_s) {
  const Proprioception p = lookahead.sim().Proprio();
  const double cone = o.dexterity_cone_deg * M_PI / 180.0;
  // Viewpoint changes before the approach.
  std::vector<std::vector<PlanStep>> premoves = {{}};
  const double yaws[] = {0.0, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6};
  const double pitches[] = {0.0, 0.2, -0.2, 0.4, -0.4};
  for (double dy : yaws) {
    for (double dp : pitches) {
      if (dy == 0.0 && dp == 0.0) continue;
      const double y = p.wrist_yaw_rad + dy, q = p.wrist_pitch_rad + dp;
      if (std::hypot(y, q) > cone) continue;
      premoves.push_back({PlanStep{HarvestOption::kReconfigureWrist, y, q}});
    }
  }
  for (double dx : {0.1, -0.1, 0.2, -0.2, 0.3, -0.3}) {
    const double x = p.base_x_m + dx;
    if (x < 0.0 || x > lookahead.sim().world().row_length_m()) continue;
    premoves.push_back({PlanStep{HarvestOption::kReposition, x}});
    if (std::abs(dx) == 0.2) {
      for (double dy : {0.4, -0.4}) {
        const double y = p.wrist_yaw_rad + dy;
        if (std::hypot(y, p.wrist_pitch_rad) > cone) continue;
        premoves.push_back({PlanStep{HarvestOption::kReposition, x},
                            PlanStep{HarvestOption::kReconfigureWrist, y, p.wrist_pitch_rad}});
      }
    }
  }
  struct Candidate {
    std::vector<PlanStep> plan;
    double bound_s = 0.0;
    size_t order = 0;
  };
  std::vector<Candidate> candidates;
  const double goals[] = {o.closest_reach_m, o.cut_reach_m - o.expert_cut_margin_m};
  for (const auto& pre : premoves) {
    for (double goal : goals) {
      for (bool lean_first : {false, true}) {
        for (double pause : {0.0, 1.0, 2.0}) {
          Candidate c;
          c.plan = pre;
          c.plan.push_back(PlanStep{HarvestOption::kApproach, goal, 0.0, lean_first});
          if (pause > 0.0) c.plan.push_back(PlanStep{HarvestOption::kPause, pause});
          c.plan.push_back(PlanStep{HarvestOption::kCut});
          // A lower bound of its duration: restorations, pauses, motion at
          // the fastest speed.
          double bound = delay_s;
          int prev = p.current_option;
          for (const PlanStep& s : c.plan) {
            int opt = static_cast<int>(s.option);
            if (s.option == HarvestOption::kApproach && lean_first) opt = static_cast<int>(HarvestOption::kLeanIn);
            if (opt != prev) bound += o.restoration_s[opt];
            prev = opt;
            if (s.option == HarvestOption::kPause) bound += s.goal;
            if (s.option == HarvestOption::kReposition) bound += std::abs(s.goal - p.base_x_m) / o.lateral_speed_mps;
            if (s.option == HarvestOption::kReconfigureWrist) {
              bound += std::max(std::abs(s.goal - p.wrist_yaw_rad), std::abs(s.goal2 - p.wrist_pitch_rad)) /
                       o.wrist_rate_max_radps;
            }
          }
          const double approach = std::max(0.0, p.camera_to_target_estimate_m - goal - 0.1) /
                                  std::max(o.approach_speed_mps, o.lean_speed_mps);
          c.bound_s = bound + approach;
          c.order = candidates.size();
          candidates.push_back(std::move(c));
        }
      }
    }
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& a, const Candidate& b) { return a.bound_s < b.bound_s; });
  ExpertPlan best;
  double best_time = std::numeric_limits<double>::infinity();
  const double t0 = p.time_s;
  // Strictly faster only: among equally fast plans the one with the
  // smallest bound (the simplest) stays.
  for (const Candidate& c : candidates) {
    if (t0 + c.bound_s >= best_time - 1e-9) break;
    PlanFollower follower(c.plan, o);
    const EpisodeOutcome out = lookahead.Rollout([&follower](const Proprioception& q) { return follower.Next(q); },
                                                 o.expert_budget_s, delay_s);
    ++best.candidates_rolled_out;
    if (out.success && out.cycle_time_s < best_time - 1e-9) {
      best_time = out.cycle_time_s;
      best.plan = c.plan;
      best.predicted = out;
    }
  }
  if (best.plan.empty()) {
    best.plan = {PlanStep{HarvestOption::kSkip}};
    best.predicted = EpisodeOutcome{};
    best.predicted.result = EpisodeResult::kSkipped;
    best.predicted.cycle_time_s = t0 + delay_s;
  }
  best.direct =
      std::none_of(best.plan.begin(), best.plan.end(), [](const PlanStep& s) { return IsViewpointChange(s.option); });
  return best;
}

namespace {

// Follows one plan, made at the first slow call.
class FixedPlanPolicy : public HarvestPolicy {
 public:
  explicit FixedPlanPolicy(const HarvestOptions& o) : o_(o) {}
  std::string Name() const override { return "always-approach"; }
  void BeginEpisode(const EpisodeContext&) override { follower_ = PlanFollower(AlwaysApproachPlan(o_), o_); }
  SlowResult Slow(const Observation&) override {
    SlowResult r;
    r.intent = follower_.current() ? static_cast<int>(follower_.current()->option) : -1;
    return r;
  }
  Action Fast(const SlowResult& cached, const Proprioception& p) override {
    if (!cached.valid) return OneHot(HarvestOption::kPause);
    return follower_.Next(p);
  }

 private:
  HarvestOptions o_;
  PlanFollower follower_;
};

// Plans once, at the first slow call; or, with `replan`, again at every
// slow call from wherever the robot is (another policy may be driving it).
class ExpertPolicy : public HarvestPolicy {
 public:
  ExpertPolicy(const HarvestOptions& o, bool replan) : o_(o), replan_(replan) {}
  std::string Name() const override { return replan_ ? "replanning-expert" : "expert"; }
  bool WantsPrivileged() const override { return true; }
  void BeginEpisode(const EpisodeContext&) override { planned_ = false; }
  void Privileged(const PrivilegedInfo& info) override {
    if ((planned_ && !replan_) || !info.lookahead) return;
    // The plan starts when this slow call's result arrives.
    const double delay = o_.slow_latency_ms ? *o_.slow_latency_ms * 1e-3 : 0.0;
    plan_ = PlanExpert(*info.lookahead, o_, delay);
    // The rest of the plan being followed, found again, keeps its follower
    // (and what it learned about stalled motions).
    if (planned_ && !follower_.done()) {
      const std::vector<PlanStep> rest(follower_.plan().begin() + static_cast<std::ptrdiff_t>(follower_.index()),
                                       follower_.plan().end());
      if (SamePlan(plan_.plan, rest)) return;
    }
    follower_ = PlanFollower(plan_.plan, o_);
    planned_ = true;
  }
  SlowResult Slow(const Observation&) override {
    SlowResult r;
    r.intent = follower_.current() ? static_cast<int>(follower_.current()->option) : -1;
    return r;
  }
  Action Fast(const SlowResult& cached, const Proprioception& p) override {
    if (!cached.valid || !planned_) return OneHot(HarvestOption::kPause);
    return follower_.Next(p);
  }

 private:
  HarvestOptions o_;
  bool replan_;
  bool planned_ = false;
  ExpertPlan plan_;
  PlanFollower follower_;
};

// Sign-gated rules on the physical sign: approach while it says helps or
// none, cut when clear at the end, change the viewpoint when it says hurts.
class OracleSignPolicy : public HarvestPolicy {
 public:
  explicit OracleSignPolicy(const HarvestOptions& o) : o_(o) {}
  std::string Name() const override { return "oracle-sign"; }
  bool WantsPrivileged() const override { return true; }
  void BeginEpisode(const EpisodeContext&) override {
    escapes_ = 0;
    have_start_ = false;
    escaping_ = false;
    follower_ = PlanFollower();
  }
  void Privileged(const PrivilegedInfo& info) override { sign_ = info.s_phys; }
  SlowResult Slow(const Observation& obs) override {
    const Proprioception& p = obs.proprio;
    if (!have_start_) {
      start_ = p;
      have_start_ = true;
    }
    if (!(escaping_ && !follower_.done())) {
      escaping_ = false;
      std::vector<PlanStep> plan;
      // An approach that ended (goal or stall) while the sign still says
      // helps cannot get closer from here: treat it as hurting.
      const bool approach_exhausted = sign_ == +1 && follower_.done() && !follower_.plan().empty() &&
                                      follower_.plan().back().option == HarvestOption::kApproach;
      if (sign_ == -1 || approach_exhausted) {
        // Escape moves, absolute about the start: wrist yaw either way,
        // pitch either way, then the base a step either way.
        const double yaw0 = start_.wrist_yaw_rad, pitch0 = start_.wrist_pitch_rad;
        const std::vector<std::vector<PlanStep>> moves = {
            {PlanStep{HarvestOption::kReconfigureWrist, yaw0 + 0.4, pitch0}},
            {PlanStep{HarvestOption::kReconfigureWrist, yaw0 - 0.4, pitch0}},
            {PlanStep{HarvestOption::kReconfigureWrist, yaw0, pitch0 + 0.3}},
            {PlanStep{HarvestOption::kReconfigureWrist, yaw0, pitch0 - 0.3}},
            {PlanStep{HarvestOption::kReconfigureWrist, yaw0, pitch0},
             PlanStep{HarvestOption::kReposition, start_.base_x_m + 0.2}},
            {PlanStep{HarvestOption::kReposition, start_.base_x_m - 0.2}}};
        if (escapes_ < static_cast<int>(moves.size())) {
          plan = moves[escapes_++];
          escaping_ = true;
        } else {
          plan = {PlanStep{HarvestOption::kSkip}};
        }
      } else if (sign_ == 0) {
        plan = {PlanStep{HarvestOption::kApproach, o_.closest_reach_m}, PlanStep{HarvestOption::kCut}};
      } else {
        plan = {PlanStep{HarvestOption::kApproach, o_.closest_reach_m}};
      }
      // The same plan again keeps its follower (and what it learned about
      // stalled motions); a new one starts over.
      if (follower_.done() || !SamePlan(plan, follower_.plan())) follower_ = PlanFollower(plan, o_);
    }
    SlowResult r;
    r.intent = follower_.current() ? static_cast<int>(follower_.current()->option) : -1;
    r.gate = static_cast<float>(sign_);
    return r;
  }
  Action Fast(const SlowResult& cached, const Proprioception& p) override {
    if (!cached.valid) return OneHot(HarvestOption::kPause);
    return follower_.Next(p);
  }

 private:
  HarvestOptions o_;
  int sign_ = 0;
  int escapes_ = 0;
  bool escaping_ = false;
  bool have_start_ = false;
  Proprioception start_;
  PlanFollower follower_;
};

// A uniformly random option at every slow tick, with random commands.
class RandomPolicy : public HarvestPolicy {
 public:
  explicit RandomPolicy(const HarvestOptions& o) : o_(o), rng_(0) {}
  std::string Name() const override { return "random"; }
  void BeginEpisode(const EpisodeContext& c) override { rng_ = Rng(MixSeed(c.seed, kRandomPolicyTag)); }
  SlowResult Slow(const Observation&) override {
    action_ = OneHot(static_cast<HarvestOption>(rng_.UniformInt(kNumHarvestOptions)));
    // rng-order: a braced list is evaluated left to right.
    action_.base_command = {rng_.Uniform(-o_.backoff_speed_mps, o_.approach_speed_mps),
                            rng_.Uniform(-o_.lateral_speed_mps, o_.lateral_speed_mps),
                            rng_.Uniform(-o_.yaw_rate_max_radps, o_.yaw_rate_max_radps)};
    // rng-order: a braced list is evaluated left to right.
    action_.arm_command = {rng_.Uniform(-o_.lean_speed_mps, o_.lean_speed_mps),
                           rng_.Uniform(-o_.wrist_rate_max_radps, o_.wrist_rate_max_radps),
                           rng_.Uniform(-o_.wrist_rate_max_radps, o_.wrist_rate_max_radps)};
    SlowResult r;
    for (int i = 0; i < kNumHarvestOptions; ++i) {
      if (action_.option_probabilities[i] > 0) r.intent = i;
    }
    return r;
  }
  Action Fast(const SlowResult& cached, const Proprioception&) override {
    if (!cached.valid) return OneHot(HarvestOption::kPause);
    return action_;
  }

 private:
  HarvestOptions o_;
  Rng rng_;
  Action action_;
};

}  // namespace

const char* ReferencePolicyName(ReferencePolicy policy) {
  switch (policy) {
    case ReferencePolicy::kAlwaysApproach: return "always-approach";
    case ReferencePolicy::kRandom: return "random";
    case ReferencePolicy::kExpert: return "expert";
    case ReferencePolicy::kOracleSign: return "oracle-sign";
  }
  return "?";
}

std::optional<ReferencePolicy> ReferencePolicyFromName(const std::string& name) {
  for (ReferencePolicy p : {ReferencePolicy::kAlwaysApproach, ReferencePolicy::kRandom, ReferencePolicy::kExpert,
                            ReferencePolicy::kOracleSign}) {
    if (name == ReferencePolicyName(p)) return p;
  }
  return std::nullopt;
}

std::unique_ptr<HarvestPolicy> MakeReferencePolicy(ReferencePolicy policy, const HarvestOptions& options) {
  switch (policy) {
    case ReferencePolicy::kAlwaysApproach: return std::make_unique<FixedPlanPolicy>(options);
    case ReferencePolicy::kRandom: return std::make_unique<RandomPolicy>(options);
    case ReferencePolicy::kExpert: return std::make_unique<ExpertPolicy>(options, false);
    case ReferencePolicy::kOracleSign: return std::make_unique<OracleSignPolicy>(options);
  }
  return nullptr;
}

std::unique_ptr<HarvestPolicy> MakeReplanningExpert(const HarvestOptions& options) {
  return std::make_unique<ExpertPolicy>(options, true);
}

}  // namespace seereach::sim
