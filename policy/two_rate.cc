#include "policy/two_rate.h"

#include <chrono>
#include <cmath>

namespace seereach::policy {

double SteadyClock::NowSeconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void SteadyClock::SleepUntil(double t_s, const std::atomic<bool>& stop) const {
  // Sleeps in slices so Stop() is honoured within 10 ms.
  while (!stop.load()) {
    const double left = t_s - NowSeconds();
    if (left <= 0) return;
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(left, 0.01)));
  }
}

void ManualClock::SleepUntil(double t_s, const std::atomic<bool>& stop) const {
  while (!stop.load() && NowSeconds() < t_s) std::this_thread::sleep_for(std::chrono::microseconds(50));
}

LatestFeatures::LatestFeatures(int tokens_times_dim, int dim) {
  for (FeaturePacket& p : slots_) {
    p.tokens.assign(tokens_times_dim, 0.0f);
    p.z.assign(dim, 0.0f);
  }
}

void LatestFeatures::Publish() {
  slots_[back_].sequence = next_sequence_++;
  // Release: the slot's contents happen-before the reader's acquire of it.
  back_ = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel) & 3u;
}

const FeaturePacket& LatestFeatures::Latest() {
  if (middle_.load(std::memory_order_relaxed) & kFresh) {
    front_ = middle_.exchange(front_, std::memory_order_acq_rel) & 3u;
  }
  return slots_[front_];
}

bool WatchdogOptions::IsValid(std::string* error) const {
  if (!(stale_after_s > 0) || !std::isfinite(stale_after_s)) {
    *error = "stale_after_s must be > 0";
    return false;
  }
  if (!(pause_after_s > stale_after_s) || !std::isfinite(pause_after_s)) {
    *error = "pause_after_s must be > stale_after_s";
    return false;
  }
  return true;
}

bool TwoRateOptions::IsValid(std::string* error) const {
  if (!(slow_rate_hz > 0 && slow_rate_hz <= 100)) {
    *error = "slow_rate_hz must be in (0, 100]";
    return false;
  }
  if (!(fast_rate_hz > 0 && fast_rate_hz <= 1000)) {
    *error = "fast_rate_hz must be in (0, 1000]";
    return false;
  }
  return watchdog.IsValid(error);
}

FastController::FastController(std::shared_ptr<const PolicyModel> model, WatchdogOptions watchdog)
    : fast_(model), watchdog_(watchdog) {
  std::string error;
  if (!watchdog_.IsValid(&error)) throw std::invalid_argument("watchdog: " + error);
  decision_.commands.assign(static_cast<size_t>(model->config().command_outputs()), 0.0f);
}

void FastController::Pause(const FeaturePacket& features, double age_s) {
  decision_.option_probabilities.fill(0.0f);
  decision_.option_probabilities[kPauseOption] = 1.0f;
  std::fill(decision_.commands.begin(), decision_.commands.end(), 0.0f);
  decision_.g_used = 0.0f;
  decision_.feature_age_s = age_s;
  decision_.feature_sequence = features.sequence;
  decision_.stale = true;
  decision_.paused = true;
}

const FastDecision& FastController::Tick(const FeaturePacket& features, double now_s, const float* proprio) {
  decision_.status = RunStatus::kOk;
  if (features.sequence == 0) {
    Pause(features, INFINITY);
    return decision_;
  }
  const double age = now_s - features.observation_time_s;
  if (!(age <= watchdog_.pause_after_s)) {
    Pause(features, age);
    return decision_;
  }
  const bool stale = age > watchdog_.stale_after_s;
  const float g = stale ? 0.0f : features.g;
  const RunStatus status = fast_.Run(
      SlowFeatures{features.tokens.data(), features.z.data(), features.intent_logits.data(), features.g}, g, proprio);
  if (status != RunStatus::kOk) {
    Pause(features, age);
    decision_.status = status;
    return decision_;
  }
  decision_.option_probabilities = fast_.option_probabilities();
  std::copy(fast_.commands().begin(), fast_.commands().end(), decision_.commands.begin());
  decision_.g_used = g;
  decision_.feature_age_s = age;
  decision_.feature_sequence = features.sequence;
  decision_.stale = stale;
  decision_.paused = false;
  return decision_;
}

RunStatus RunSlowAndPublish(SlowBranch& slow, const float* rgbd, const int32_t* instruction, const float* proprio,
                            double observation_time_s, LatestFeatures& out) {
  const RunStatus status = slow.Run(rgbd, instruction, proprio);
  if (status != RunStatus::kOk) return status;
  FeaturePacket& p = out.back();
  std::copy(slow.tokens().begin(), slow.tokens().end(), p.tokens.begin());
  std::copy(slow.z().begin(), slow.z().end(), p.z.begin());
  p.intent_logits = slow.intent_logits();
  p.sign_probabilities = slow.sign_probabilities();
  p.g = slow.g();
  p.observation_time_s = observation_time_s;
  out.Publish();
  return status;
}

TwoRateRunner::TwoRateRunner(std::shared_ptr<const PolicyModel> model, TwoRateOptions options, const Clock* clock,
                             SlowSource slow_source, FastSource fast_source, Sink sink)
    : model_(model),
      options_(options),
      clock_(clock),
      slow_source_(std::move(slow_source)),
      fast_source_(std::move(fast_source)),
      sink_(std::move(sink)),
      latest_(model->config().tokens() * model->config().feature_dim(), model->config().feature_dim()),
      slow_(model),
      fast_(model, options.watchdog) {
  std::string error;
  if (!options_.IsValid(&error)) throw std::invalid_argument("two-rate options: " + error);
  const ModelConfig& c = model->config();
  inputs_.rgbd.assign(4 * static_cast<size_t>(c.image_height) * c.image_width, 0.0f);
  inputs_.instruction.assign(kInstructionLength, 0);
  inputs_.proprio.assign(kProprioSize, 0.0f);
}

TwoRateRunner::~TwoRateRunner() { Stop(); }

void TwoRateRunner::Start() {
  stop_ = false;
  slow_thread_ = std::thread([this] { SlowLoop(); });
  fast_thread_ = std::thread([this] { FastLoop(); });
}

void TwoRateRunner::Stop() {
  stop_ = true;
  if (slow_thread_.joinable()) slow_thread_.join();
  if (fast_thread_.joinable()) fast_thread_.join();
}

void TwoRateRunner::SlowLoop() {
  const double period = 1.0 / options_.slow_rate_hz;
  double next = clock_->NowSeconds();
  while (!stop_.load()) {
    clock_->SleepUntil(next, stop_);
    if (stop_.load()) break;
    const double now = clock_->NowSeconds();
    const ModelConfig& c = model_->config();
    const size_t rgbd_size = 4 * static_cast<size_t>(c.image_height) * c.image_width;
    // A source that hands over inputs of the wrong size is skipped, never read past.
    if (slow_source_(now, &inputs_) && inputs_.rgbd.size() == rgbd_size &&
        inputs_.instruction.size() == static_cast<size_t>(kInstructionLength) &&
        inputs_.proprio.size() == static_cast<size_t>(kProprioSize)) {
      RunSlowAndPublish(slow_, inputs_.rgbd.data(), inputs_.instruction.data(), inputs_.proprio.data(),
                        inputs_.observation_time_s, latest_);
      slow_runs_.fetch_add(1);
    }
    // A late tick is not made up: the next one is a period after this one.
    next = std::max(next + period, clock_->NowSeconds());
  }
}

void TwoRateRunner::FastLoop() {
  const double period = 1.0 / options_.fast_rate_hz;
  std::array<float, kProprioSize> proprio{};
  double next = clock_->NowSeconds();
  while (!stop_.load()) {
    clock_->SleepUntil(next, stop_);
    if (stop_.load()) break;
    const double now = clock_->NowSeconds();
    fast_source_(now, proprio.data());
    const FastDecision& d = fast_.Tick(latest_.Latest(), now, proprio.data());
    fast_ticks_.fetch_add(1);
    sink_(now, d);
    next = std::max(next + period, clock_->NowSeconds());
  }
}

}  // namespace seereach::policy
