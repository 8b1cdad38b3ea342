#pragma once
// The policy interface of the closed-loop harvest simulator (docs/harvest.md).
//
// A policy is two callbacks, as a two-rate robot runs it:
//   Slow  at 1-2 Hz: a fresh observation (wrist RGB-D, proprioception,
//         instruction tokens) -> cached features / intent (SlowResult);
//   Fast  every control tick (10 Hz default): the latest SlowResult that has
//         finished computing and the current proprioception -> the Action:
//         a distribution over the eight options and the continuous commands
//         for the base stream and the arm stream.
// The simulator acts on the option with the highest probability (ties: the
// lowest index), so a deterministic policy gives a deterministic episode.
//
// This header carries no Eigen, OpenCV or scene types on purpose: a trained
// model's runtime and the trainer implement HarvestPolicy without linking
// the simulator. Nothing here is ground truth; a built-in reference policy
// that uses ground truth (the expert, the oracle sign) receives it through
// Privileged(), which the simulator calls only for policies that ask.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace seereach::sim {

// The eight options (docs/harvest.md "Options"). The order is part of the
// log format and of a model's output layout.
enum class HarvestOption : int8_t {
  kApproach = 0,          // stabilize and approach: the base walks towards the target
  kLeanIn = 1,            // the arm extends along the line of sight
  kReposition = 2,        // the base steps sideways along the row: a new line of sight
  kBackOff = 3,           // the base walks back and the arm retracts
  kReconfigureWrist = 4,  // the wrist camera turns about the target within the dexterity cone
  kPause = 5,             // hold still; leaves sway
  kSkip = 6,              // give up on the target: ends the episode, no harvest, no damage
  kCut = 7,               // irreversible: ends the episode
};
inline constexpr int kNumHarvestOptions = 8;
const char* HarvestOptionName(HarvestOption option);

// The robot's own state as its encoders and its target estimate give it.
struct Proprioception {
  double time_s = 0.0;
  // Base pose on the ground: the arm root's position (x along the row, y
  // away from the row plane) and the heading (yaw about z, 0 = facing +x).
  double base_x_m = 0.0;
  double base_y_m = 0.0;
  double base_heading_rad = 0.0;
  // Arm: extension along the line of sight, wrist camera angles about the
  // estimated target (yaw about world z, pitch up), relative to the line
  // from the arm root to the estimated target.
  double arm_extension_m = 0.0;
  double wrist_yaw_rad = 0.0;
  double wrist_pitch_rad = 0.0;
  // The robot's estimate of the target (world, metres) and its own camera
  // distance to it: the estimate, not the truth.
  std::array<double, 3> target_estimate_m = {0.0, 0.0, 0.0};
  double camera_to_target_estimate_m = 0.0;
  int current_option = static_cast<int>(HarvestOption::kPause);
  double option_elapsed_s = 0.0;  // since the current option was chosen
  bool restoring = false;         // the current option's restoration time is still running
};

// Proprioception as the 14 floats a dataset stores (obs/proprio, names in
// its /meta) and a trained model reads, in this order.
inline constexpr int kProprioVectorSize = 14;
inline std::array<float, kProprioVectorSize> ProprioVector(const Proprioception& p) {
  return {static_cast<float>(p.time_s),
          static_cast<float>(p.base_x_m),
          static_cast<float>(p.base_y_m),
          static_cast<float>(p.base_heading_rad),
          static_cast<float>(p.arm_extension_m),
          static_cast<float>(p.wrist_yaw_rad),
          static_cast<float>(p.wrist_pitch_rad),
          static_cast<float>(p.target_estimate_m[0]),
          static_cast<float>(p.target_estimate_m[1]),
          static_cast<float>(p.target_estimate_m[2]),
          static_cast<float>(p.camera_to_target_estimate_m),
          static_cast<float>(p.current_option),
          static_cast<float>(p.option_elapsed_s),
          p.restoring ? 1.0f : 0.0f};
}

struct Observation {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;        // height x width x 3, row-major, sRGB
  std::vector<uint16_t> depth_mm;  // height x width, z-depth with sensor noise, 0 = no reading
  Proprioception proprio;
  std::vector<int32_t> instruction_tokens;  // fixed vocabulary (HarvestVocabulary())
  double time_s = 0.0;                      // when the image was taken
};

// What the slow branch caches for the fast one.
struct SlowResult {
  bool valid = false;  // false until the first slow call has finished
  double observation_time_s = 0.0;
  std::vector<float> features;  // model-defined
  int intent = -1;              // model-defined, e.g. the option the slow branch proposes
  std::array<float, 3> sign_probabilities = {0.0f, 0.0f,
                                             0.0f};  // helps, hurts, ambiguous (if the model has a sign head)
  float gate = 0.0f;                                 // E[s], if the model has a gate
};

struct Action {
  std::array<double, kNumHarvestOptions> option_probabilities = {};
  // Base stream: forward speed (m/s, towards the target; negative backs
  // off), lateral speed along the row (m/s, + = world +x), yaw rate (rad/s).
  std::array<double, 3> base_command = {0.0, 0.0, 0.0};
  // Arm stream: extension rate (m/s), wrist yaw rate and wrist pitch rate (rad/s).
  std::array<double, 3> arm_command = {0.0, 0.0, 0.0};
};

// Ground truth for the built-in reference policies only.
class HarvestLookahead;  // sim/harvest.h: rolls the true world forward
struct PrivilegedInfo {
  int s_phys = 0;  // physical sign at this slow tick (sim/approach_sign.h)
  double visible_fraction = 0.0;
  const HarvestLookahead* lookahead = nullptr;
};

struct EpisodeContext {
  int64_t episode_id = 0;
  uint64_t seed = 0;  // the episode's policy seed
  double tick_s = 0.1;
};

class HarvestPolicy {
 public:
  virtual ~HarvestPolicy() = default;
  virtual std::string Name() const = 0;
  // Called once before the first tick of every episode.
  virtual void BeginEpisode(const EpisodeContext& context) { (void)context; }
  // True for reference policies that use ground truth.
  virtual bool WantsPrivileged() const { return false; }
  // Called just before Slow() when WantsPrivileged().
  virtual void Privileged(const PrivilegedInfo& info) { (void)info; }
  virtual SlowResult Slow(const Observation& observation) = 0;
  virtual Action Fast(const SlowResult& cached, const Proprioception& proprio) = 0;
};

// The instruction vocabulary: token id = index. Fixed; ids are part of the
// observation format. Unknown words map to "<unk>".
const std::vector<std::string>& HarvestVocabulary();
std::vector<int32_t> TokenizeInstruction(const std::string& text);

}  // namespace seereach::sim
