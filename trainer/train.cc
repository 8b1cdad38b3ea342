// The training loop: batches from the in-memory splits (seeded
// permutation, a prefetch thread), AdamW with a schedule and gradient
// clipping, evaluation, metrics, checkpoints and bit-identical resume, and
// gradient all-reduce across processes with c10d's Gloo backend.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <fstream>
#include <mutex>
#include <numeric>
#include <optional>
#include <sstream>
#include <thread>

#include <fmt/format.h>
// First: torch/nn/utils/clip_grad.h uses Tensor and std::vector without
// including them.
#include <torch/types.h>

#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adamw.h>
#include <torch/serialize.h>
#include <torch/utils.h>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "core/atomic_file.h"
#include "core/blas_threads.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/rng.h"
#include "trainer/dataset_reader.h"
#include "trainer/losses.h"
#include "trainer/policy_model.h"
#include "trainer/train.h"

namespace fs = std::filesystem;

namespace seereach::trainer {
namespace {

constexpr uint64_t kShuffleTag = 0x5348;
constexpr uint64_t kAugmentTag = 0x4155;

// ---- Data --------------------------------------------------------------------

struct Normalisation {
  std::vector<float> proprio_mean, proprio_std, command_scale;
};

// Train-split statistics over finite values (a non-finite value is reported
// when its batch is drawn, with the step).
Normalisation ComputeNormalisation(const SplitData& s) {
  Normalisation n;
  for (int j = 0; j < kProprioSize; ++j) {
    double sum = 0, sq = 0;
    int64_t count = 0;
    for (int64_t i = 0; i < s.size; ++i) {
      const double v = s.proprio[i * kProprioSize + j];
      if (!std::isfinite(v)) continue;
      sum += v;
      sq += v * v;
      ++count;
    }
    const double mean = count ? sum / count : 0.0;
    const double var = count ? std::max(0.0, sq / count - mean * mean) : 1.0;
    n.proprio_mean.push_back(static_cast<float>(mean));
    n.proprio_std.push_back(static_cast<float>(std::max(1e-3, std::sqrt(var))));
  }
  const int k = s.action_chunk;
  for (int c = 0; c < kCommandChannels; ++c) {
    double sum = 0, sq = 0;
    int64_t count = 0;
    for (int64_t i = 0; i < s.size; ++i) {
      for (int t = 0; t < k; ++t) {
        if (!s.action_mask[i * k + t]) continue;
        const double v = s.actions[i * 6 * k + t * 6 + c];
        if (!std::isfinite(v)) continue;
        sum += v;
        sq += v * v;
        ++count;
      }
    }
    const double mean = count ? sum / count : 0.0;
    const double var = count ? std::max(0.0, sq / count - mean * mean) : 1.0;
    n.command_scale.push_back(static_cast<float>(std::max(1e-3, std::sqrt(var))));
  }
  return n;
}

struct Augment {
  double color_jitter = 0.0;
  double depth_noise_mm = 0.0;
};

struct Batch {
  int64_t step = 0;
  std::vector<int64_t> indices;  // this rank's samples
  int64_t global_size = 0;       // samples of the global batch (all ranks)
  double global_mask_ticks = 0;  // valid command-chunk steps of the global batch
  double local_mask_ticks = 0;
  double global_option_ticks = 0;  // fast ticks with an option label in the global batch
  double local_option_ticks = 0;
  // Per sample: rgbd, instruction, proprio (the slow tick's), sign_target,
  // gate_target, visible_fraction, in_band. Per supervised fast tick
  // (ticks_per_sample rows per sample, sample-major): fast_proprio, option
  // (-100 = no label, cross_entropy's ignore index), actions_normalised,
  // action_mask.
  int ticks_per_sample = 1;
  torch::Tensor rgbd, instruction, proprio, sign_target, gate_target, visible_fraction, in_band;
  torch::Tensor fast_proprio, option, actions_normalised, action_mask;
};

// Fast ticks per sample that supervise the fast part (TrainConfig::action_ticks).
int TicksPerSample(const TrainConfig& config, int action_chunk) {
  return config.action_ticks == "slow_tick" ? 1 : action_chunk;
}

// Labelled fast ticks and valid command steps of samples `indices`, counted
// as MakeBatch counts them.
std::pair<double, double> CountTicks(const SplitData& s, const std::vector<int64_t>& indices, int ticks_per_sample) {
  const int k = s.action_chunk;
  double options = 0, steps = 0;
  for (int64_t i : indices) {
    for (int t = 0; t < ticks_per_sample; ++t) {
      options += s.fast_option[i * k + t] >= 0;
      for (int u = 0; u < k; ++u) steps += s.fast_action_mask[(i * k + t) * k + u];
    }
  }
  return {options, steps};
}

// Fills a batch from samples `indices` of `s`. Augmentation draws from
// Rng(seed, step, sample position), so it does not depend on threads or
// on where a run was resumed.
Batch MakeBatch(const SplitData& s, const std::vector<int64_t>& indices, const std::vector<float>& command_scale,
                const Augment& augment, uint64_t seed, int64_t step, int ticks_per_sample) {
  const int64_t n = static_cast<int64_t>(indices.size());
  const int h = s.height, w = s.width, k = s.action_chunk;
  const int64_t hw = static_cast<int64_t>(h) * w;
  const int per = ticks_per_sample;
  Batch b;
  b.step = step;
  b.indices = indices;
  b.ticks_per_sample = per;
  b.rgbd = torch::empty({n, 4, h, w});
  b.instruction = torch::empty({n, kInstructionLength}, torch::kInt64);
  b.proprio = torch::empty({n, kProprioSize});
  b.fast_proprio = torch::empty({n * per, kProprioSize});
  b.option = torch::empty({n * per}, torch::kInt64);
  b.actions_normalised = torch::empty({n * per, 6 * k});
  b.action_mask = torch::empty({n * per, k});
  b.sign_target = torch::empty({n, 3});
  b.gate_target = torch::empty({n});
  b.visible_fraction = torch::empty({n});
  b.in_band = torch::empty({n}, torch::kUInt8);
  float* rgbd = b.rgbd.data_ptr<float>();
  int64_t* instr = b.instruction.data_ptr<int64_t>();
  float* proprio = b.proprio.data_ptr<float>();
  float* fast_proprio = b.fast_proprio.data_ptr<float>();
  int64_t* option = b.option.data_ptr<int64_t>();
  float* actions = b.actions_normalised.data_ptr<float>();
  float* mask = b.action_mask.data_ptr<float>();
  float* target = b.sign_target.data_ptr<float>();
  float* gate = b.gate_target.data_ptr<float>();
  float* visible = b.visible_fraction.data_ptr<float>();
  uint8_t* band = b.in_band.data_ptr<uint8_t>();
  const bool augmenting = augment.color_jitter > 0.0 || augment.depth_noise_mm > 0.0;
  for (int64_t j = 0; j < n; ++j) {
    const int64_t i = indices[j];
    float gain[3] = {1.0f, 1.0f, 1.0f}, offset[3] = {0.0f, 0.0f, 0.0f};
    std::optional<Rng> rng;
    if (augmenting) {
      rng.emplace(seed ^ kAugmentTag, static_cast<uint64_t>(step) * 1000003ULL + static_cast<uint64_t>(j));
      for (int c = 0; c < 3; ++c) {
        gain[c] = static_cast<float>(1.0 + rng->Uniform(-augment.color_jitter, augment.color_jitter));
        offset[c] = static_cast<float>(rng->Uniform(-augment.color_jitter, augment.color_jitter) * 0.5);
      }
    }
    const uint8_t* rgb = &s.rgb[i * hw * 3];
    for (int c = 0; c < 3; ++c) {
      float* plane = rgbd + (j * 4 + c) * hw;
      for (int64_t p = 0; p < hw; ++p) {
        const float v = static_cast<float>(rgb[p * 3 + c]) / 255.0f;
        plane[p] = augmenting ? std::clamp(v * gain[c] + offset[c], 0.0f, 1.0f) : v;
      }
    }
    const uint16_t* depth = &s.depth_mm[i * hw];
    float* dplane = rgbd + (j * 4 + 3) * hw;
    for (int64_t p = 0; p < hw; ++p) {
      double d = depth[p];
      if (d > 0 && augment.depth_noise_mm > 0.0) d = std::max(1.0, d + rng->Normal(0.0, augment.depth_noise_mm));
      dplane[p] = d > 0 ? static_cast<float>(std::min(d, 2000.0) / 2000.0) : 0.0f;
    }
    for (int t = 0; t < kInstructionLength; ++t)
      instr[j * kInstructionLength + t] = s.instruction[i * kInstructionLength + t];
    for (int t = 0; t < kProprioSize; ++t) proprio[j * kProprioSize + t] = s.proprio[i * kProprioSize + t];
    for (int f = 0; f < per; ++f) {
      const int64_t src = i * k + f;  // fast tick f of sample i in SplitData's fast_* arrays
      const int64_t dst = j * per + f;
      for (int t = 0; t < kProprioSize; ++t)
        fast_proprio[dst * kProprioSize + t] = s.fast_proprio[src * kProprioSize + t];
      option[dst] = s.fast_option[src] >= 0 ? s.fast_option[src] : -100;
      b.local_option_ticks += s.fast_option[src] >= 0;
      for (int t = 0; t < k; ++t) {
        const bool valid = s.fast_action_mask[src * k + t] != 0;
        mask[dst * k + t] = valid ? 1.0f : 0.0f;
        b.local_mask_ticks += valid;
        for (int c = 0; c < 6; ++c) {
          // Steps past the episode's end carry no command; they are masked
          // out of the loss and zeroed here so they cannot poison it.
          actions[dst * 6 * k + t * 6 + c] = valid ? s.fast_actions[src * 6 * k + t * 6 + c] / command_scale[c] : 0.0f;
        }
      }
    }
    for (int c = 0; c < 3; ++c) target[j * 3 + c] = s.sign_target[i * 3 + c];
    gate[j] = s.gate_target[i];
    visible[j] = s.visible_fraction[i];
    band[j] = s.in_band[i];
  }
  b.global_size = n;
  b.global_mask_ticks = b.local_mask_ticks;
  b.global_option_ticks = b.local_option_ticks;
  return b;
}

// The sample order: a seeded Fisher-Yates permutation per epoch, read as one
// stream of positions, so step s's batch is a function of (seed, s) alone.
class Sampler {
 public:
  Sampler(int64_t size, uint64_t seed) : size_(size), seed_(seed) {}
  std::vector<int64_t> GlobalBatch(int64_t step, int batch_size) {
    std::vector<int64_t> out;
    for (int64_t p = step * batch_size; p < (step + 1) * batch_size; ++p) {
      const int64_t epoch = p / size_;
      if (epoch != epoch_) {
        epoch_ = epoch;
        perm_.resize(size_);
        std::iota(perm_.begin(), perm_.end(), 0);
        Rng rng(seed_ ^ kShuffleTag, static_cast<uint64_t>(epoch));
        for (int64_t i = size_ - 1; i > 0; --i)
          std::swap(perm_[i], perm_[rng.UniformInt(static_cast<uint64_t>(i + 1))]);
      }
      out.push_back(perm_[p % size_]);
    }
    return out;
  }

 private:
  int64_t size_;
  uint64_t seed_;
  int64_t epoch_ = -1;
  std::vector<int64_t> perm_;
};

// Builds the batches of steps [first, last) on a worker thread, two ahead.
class Prefetcher {
 public:
  Prefetcher(const SplitData& data, const std::vector<float>& command_scale, const TrainConfig& config, int rank,
             int world_size, int64_t first, int64_t last)
      : thread_([=, &data, this] {
          try {
            Sampler sampler(data.size, config.seed);
            const Augment augment{config.color_jitter, config.depth_noise_mm};
            const int local = config.batch_size / world_size;
            for (int64_t step = first; step < last; ++step) {
              const std::vector<int64_t> global = sampler.GlobalBatch(step, config.batch_size);
              const int per = TicksPerSample(config, data.action_chunk);
              const auto [global_options, global_steps] = CountTicks(data, global, per);
              const std::vector<int64_t> mine(global.begin() + rank * local, global.begin() + (rank + 1) * local);
              Batch b = MakeBatch(data, mine, command_scale, augment, config.seed, step, per);
              b.global_size = config.batch_size;
              b.global_mask_ticks = global_steps;
              b.global_option_ticks = global_options;
              std::unique_lock<std::mutex> lock(mutex_);
              space_.wait(lock, [&] { return stop_ || queue_.size() < 2; });
              if (stop_) return;
              queue_.push_back(std::move(b));
              ready_.notify_one();
            }
          } catch (...) {
            // Rethrown by Next() as it was thrown, so an InputError stays one.
            std::lock_guard<std::mutex> lock(mutex_);
            error_ = std::current_exception();
            ready_.notify_one();
          }
        }) {}
  ~Prefetcher() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
      space_.notify_all();
    }
    thread_.join();
  }
  Batch Next() {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait(lock, [&] { return !queue_.empty() || error_ != nullptr; });
    if (queue_.empty()) std::rethrow_exception(error_);
    Batch b = std::move(queue_.front());
    queue_.pop_front();
    space_.notify_one();
    return b;
  }

 private:
  std::mutex mutex_;
  std::condition_variable ready_, space_;
  std::deque<Batch> queue_;
  bool stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;
};

// ---- Forward, loss, evaluation ----------------------------------------------

struct StepResult {
  LossTerms terms;
  SlowOutputs slow;
  FastOutputs fast;
};

StepResult Forward(PolicyModelImpl& model, const TrainConfig& config, const torch::Tensor& sign_class_weights,
                   const Batch& b, bool scale_to_global) {
  StepResult r;
  r.slow = model.SlowPart(b.rgbd, b.instruction, b.proprio);
  // Every supervised fast tick reads its sample's slow features, as the
  // runtime's fast branch reads the cached ones.
  const auto per_tick = [&](const torch::Tensor& x) {
    return b.ticks_per_sample == 1 ? x : x.repeat_interleave(b.ticks_per_sample, 0);
  };
  r.fast = model.FastPart(per_tick(r.slow.tokens), per_tick(r.slow.z), per_tick(r.slow.intent_logits),
                          per_tick(r.slow.g), b.fast_proprio);
  LossInputs in;
  in.option_logits = r.fast.option_logits;
  in.commands_normalised = r.fast.commands_normalised;
  in.sign_logits = r.slow.sign_logits;
  in.g = r.slow.g;
  in.option = b.option;
  in.actions_normalised = b.actions_normalised;
  in.action_mask = b.action_mask;
  in.sign_target = b.sign_target;
  in.gate_target = b.gate_target;
  in.visible_fraction = b.visible_fraction;
  r.terms = ComputeLoss(config.variant,
                        LossWeights{config.lambda_sign, config.lambda_gate, config.lambda_cmd, sign_class_weights}, in);
  if (scale_to_global) {
    // Per-rank means re-weighted to this rank's share of the global batch,
    // so the sum over ranks of the gradients is the global batch's gradient.
    const double sample_share = static_cast<double>(b.indices.size()) / static_cast<double>(b.global_size);
    const double tick_share = b.local_mask_ticks / std::max(1.0, b.global_mask_ticks);
    const double option_share = b.local_option_ticks / std::max(1.0, b.global_option_ticks);
    LossTerms& t = r.terms;
    t.option_ce = t.option_ce * option_share;
    t.command_mse = t.command_mse * tick_share;
    t.sign = t.sign * sample_share;
    t.gate = t.gate * sample_share;
    t.total =
        t.option_ce + config.lambda_cmd * t.command_mse + config.lambda_sign * t.sign + config.lambda_gate * t.gate;
  }
  return r;
}

// Non-finite values in a batch's inputs: the first sample that has one.
void CheckBatchFinite(const Batch& b, const SplitData& s, const fs::path& dataset, const std::string& last_good) {
  const std::pair<const char*, const torch::Tensor*> fields[] = {{"obs/proprio", &b.proprio},
                                                                 {"fast/proprio", &b.fast_proprio},
                                                                 {"fast/command", &b.actions_normalised},
                                                                 {"sign/target", &b.sign_target},
                                                                 {"sign/gate_target", &b.gate_target},
                                                                 {"sign/visible_fraction", &b.visible_fraction}};
  const int64_t samples = static_cast<int64_t>(b.indices.size());
  for (const auto& [name, tensor] : fields) {
    const torch::Tensor bad = tensor->view({tensor->size(0), -1}).isfinite().logical_not().any(1);
    if (!bad.any().item<bool>()) continue;
    // Per-tick tensors have ticks_per_sample rows per sample.
    const int64_t j = bad.nonzero()[0][0].item<int64_t>() / (tensor->size(0) / samples);
    throw InputError(Issue{dataset.string(), s.SampleName(b.indices[j]), name,
                           fmt::format("non-finite value in the batch of step {} (stopped; last good checkpoint: {})",
                                       b.step + 1, last_good)});
  }
}

struct EvalMetrics {
  double loss = 0, option_ce = 0, command_mse = 0, sign = 0, gate = 0;
  double sign_acc = NAN, sign_acc_in_band = NAN, sign_acc_out_band = NAN;
  double option_acc = 0, command_rmse = 0, gate_corr = NAN;
  // Recall of each sign class (helps, hurts, ambiguous; argmax of the
  // target) and their mean over the classes present: accuracy alone rewards
  // always answering the majority class.
  double sign_recall[3] = {NAN, NAN, NAN};
  double sign_balanced_acc = NAN;
  int64_t samples = 0;
  Json ToJson() const {
    auto num = [](double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); };
    return Json{{"loss", num(loss)},
                {"option_ce", num(option_ce)},
                {"command_mse", num(command_mse)},
                {"sign_loss", num(sign)},
                {"gate_loss", num(gate)},
                {"sign_acc", num(sign_acc)},
                {"sign_acc_in_band", num(sign_acc_in_band)},
                {"sign_acc_out_band", num(sign_acc_out_band)},
                {"option_acc", num(option_acc)},
                {"command_rmse", num(command_rmse)},
                {"gate_corr", num(gate_corr)},
                {"sign_recall_helps", num(sign_recall[0])},
                {"sign_recall_hurts", num(sign_recall[1])},
                {"sign_recall_ambiguous", num(sign_recall[2])},
                {"sign_balanced_acc", num(sign_balanced_acc)},
                {"samples", samples}};
  }
};

EvalMetrics Evaluate(PolicyModelImpl& model, const TrainConfig& config, const torch::Tensor& sign_class_weights,
                     const SplitData& valid, const std::vector<float>& command_scale) {
  torch::NoGradGuard no_grad;
  model.eval();
  EvalMetrics m;
  int64_t sign_hits = 0, in_hits = 0, in_total = 0, out_hits = 0, out_total = 0, option_hits = 0;
  int64_t class_hits[3] = {0, 0, 0}, class_total[3] = {0, 0, 0};
  double sq_sum = 0, ticks = 0, option_ticks = 0;
  std::vector<double> g_all, e_all;
  const bool has_sign =
      config.variant == Variant::kFull || config.variant == Variant::kNoGate || config.variant == Variant::kRegression;
  for (int64_t first = 0; first < valid.size; first += config.batch_size) {
    std::vector<int64_t> idx;
    for (int64_t i = first; i < std::min(valid.size, first + config.batch_size); ++i) idx.push_back(i);
    const Batch b = MakeBatch(valid, idx, command_scale, Augment{}, 0, 0, TicksPerSample(config, valid.action_chunk));
    const StepResult r = Forward(model, config, sign_class_weights, b, false);
    const double n = static_cast<double>(idx.size());
    m.loss += r.terms.total.item<double>() * n;
    m.option_ce += r.terms.option_ce.item<double>() * b.local_option_ticks;
    option_ticks += b.local_option_ticks;
    m.sign += r.terms.sign.item<double>() * n;
    m.gate += r.terms.gate.item<double>() * n;
    const torch::Tensor mask = b.action_mask.unsqueeze(2).expand({-1, -1, kCommandChannels});
    const torch::Tensor diff = (r.fast.commands_normalised - b.actions_normalised).view_as(mask);
    sq_sum += (diff.square() * mask).sum().item<double>();
    ticks += mask.sum().item<double>();
    option_hits += r.fast.option_logits.argmax(1).eq(b.option).sum().item<int64_t>();
    const torch::Tensor truth = b.sign_target.argmax(1);
    torch::Tensor hit;
    if (has_sign) hit = r.slow.sign_probs.argmax(1).eq(truth);
    for (int64_t j = 0; j < static_cast<int64_t>(idx.size()); ++j) {
      g_all.push_back(r.slow.g[j].item<double>());
      e_all.push_back(b.gate_target[j].item<double>());
      if (!has_sign) continue;
      const bool h = hit[j].item<bool>();
      sign_hits += h;
      const int64_t c = truth[j].item<int64_t>();
      class_total[c]++;
      class_hits[c] += h;
      if (b.in_band[j].item<uint8_t>()) {
        in_total++;
        in_hits += h;
      } else {
        out_total++;
        out_hits += h;
      }
    }
    m.samples += static_cast<int64_t>(idx.size());
  }
  const double n = static_cast<double>(m.samples);
  m.loss /= n;
  m.option_ce /= std::max(1.0, option_ticks);
  m.sign /= n;
  m.gate /= n;
  m.command_mse = sq_sum / std::max(1.0, ticks);
  m.command_rmse = std::sqrt(m.command_mse);
  m.option_acc = option_hits / std::max(1.0, option_ticks);
  if (has_sign) {
    m.sign_acc = sign_hits / n;
    if (in_total) m.sign_acc_in_band = static_cast<double>(in_hits) / in_total;
    if (out_total) m.sign_acc_out_band = static_cast<double>(out_hits) / out_total;
    double recall_sum = 0;
    int present = 0;
    for (int c = 0; c < 3; ++c) {
      if (!class_total[c]) continue;
      m.sign_recall[c] = static_cast<double>(class_hits[c]) / class_total[c];
      recall_sum += m.sign_recall[c];
      present++;
    }
    if (present) m.sign_balanced_acc = recall_sum / present;
  }
  const double gm = std::accumulate(g_all.begin(), g_all.end(), 0.0) / n;
  const double em = std::accumulate(e_all.begin(), e_all.end(), 0.0) / n;
  double sgg = 0, see = 0, sge = 0;
  for (size_t i = 0; i < g_all.size(); ++i) {
    sgg += (g_all[i] - gm) * (g_all[i] - gm);
    see += (e_all[i] - em) * (e_all[i] - em);
    sge += (g_all[i] - gm) * (e_all[i] - em);
  }
  if (sgg > 0 && see > 0) m.gate_corr = sge / std::sqrt(sgg * see);
  model.train();
  return m;
}

double LearningRate(const TrainConfig& c, int64_t step) {
  if (step < c.warmup_steps) return c.lr * static_cast<double>(step + 1) / c.warmup_steps;
  if (c.schedule == "constant") return c.lr;
  if (c.schedule == "step") return c.lr * std::pow(c.gamma, static_cast<double>(step / c.step_size));
  const double span = std::max<int64_t>(1, c.steps - c.warmup_steps);
  const double progress = std::min(1.0, static_cast<double>(step - c.warmup_steps) / span);
  const double low = c.lr * c.min_lr_fraction;
  return low + (c.lr - low) * 0.5 * (1.0 + std::cos(M_PI * progress));
}

// ---- Run directory, metrics, curve ------------------------------------------

std::string StepName(int64_t step) { return fmt::format("{:06d}", step); }

struct MetricRow {
  int64_t step = 0;
  std::string split;
  double loss = 0;
};

const char* kCsvHeader =
    "step,split,loss,option_ce,command_mse,sign_loss,gate_loss,lr,samples_per_s,sign_acc,sign_acc_in_band,"
    "sign_acc_out_band,option_acc,command_rmse,gate_corr,sign_recall_helps,sign_recall_hurts,sign_recall_ambiguous,"
    "sign_balanced_acc\n";

std::string CsvCell(const Json& j, const char* key) {
  if (!j.contains(key) || j.at(key).is_null()) return "";
  return fmt::format("{}", j.at(key).get<double>());
}

std::string CsvLine(const Json& row) {
  std::string line = fmt::format("{},{}", row.at("step").get<int64_t>(), row.at("split").get<std::string>());
  for (const char* key :
       {"loss", "option_ce", "command_mse", "sign_loss", "gate_loss", "lr", "samples_per_s", "sign_acc",
        "sign_acc_in_band", "sign_acc_out_band", "option_acc", "command_rmse", "gate_corr", "sign_recall_helps",
        "sign_recall_hurts", "sign_recall_ambiguous", "sign_balanced_acc"}) {
    line += "," + CsvCell(row, key);
  }
  return line + "\n";
}

// Keeps the rows of steps <= `step` (drops a torn last line); returns them.
std::vector<Json> TruncateMetrics(const fs::path& dir, int64_t step) {
  std::vector<Json> rows;
  if (fs::exists(dir / "metrics.jsonl")) {
    std::istringstream in(ReadFileBytes(dir / "metrics.jsonl"));
    std::string line;
    while (std::getline(in, line)) {
      try {
        Json j = Json::parse(line);
        if (j.at("step").get<int64_t>() <= step) rows.push_back(std::move(j));
      } catch (const std::exception&) {
        break;
      }
    }
  }
  std::string jsonl, csv = kCsvHeader;
  for (const Json& r : rows) {
    jsonl += r.dump() + "\n";
    csv += CsvLine(r);
  }
  AtomicWriteFile(dir / "metrics.jsonl", jsonl);
  AtomicWriteFile(dir / "metrics.csv", csv);
  return rows;
}

void WriteCurve(const fs::path& file, const std::vector<MetricRow>& rows, const std::string& title) {
  const double w = 640, h = 360, left = 60, right = 20, top = 30, bottom = 40;
  int64_t max_step = 1;
  double lo = INFINITY, hi = -INFINITY;
  for (const MetricRow& r : rows) {
    if (!std::isfinite(r.loss)) continue;
    max_step = std::max(max_step, r.step);
    lo = std::min(lo, r.loss);
    hi = std::max(hi, r.loss);
  }
  if (!std::isfinite(lo)) lo = 0, hi = 1;
  if (hi - lo < 1e-9) hi = lo + 1;
  auto x = [&](int64_t s) { return left + (w - left - right) * static_cast<double>(s) / max_step; };
  auto y = [&](double v) { return top + (h - top - bottom) * (1.0 - (v - lo) / (hi - lo)); };
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" "
      "font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
      "<text x=\"{}\" y=\"18\">{}</text>\n"
      "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n"
      "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n"
      "<text x=\"{}\" y=\"{}\">step {}</text><text x=\"{}\" y=\"{}\">0</text>\n"
      "<text x=\"4\" y=\"{}\">{:.3g}</text><text x=\"4\" y=\"{}\">{:.3g}</text>\n",
      w, h, left, title, left, h - bottom, w - right, h - bottom, left, top, left, h - bottom, w - right - 60, h - 10,
      max_step, left, h - 10, y(hi) + 4, hi, y(lo) + 4, lo);
  for (const auto& [split, colour] : {std::pair<std::string, std::string>{"train", "#1f77b4"}, {"valid", "#d62728"}}) {
    std::string points;
    for (const MetricRow& r : rows) {
      if (r.split == split && std::isfinite(r.loss)) points += fmt::format("{:.1f},{:.1f} ", x(r.step), y(r.loss));
    }
    svg += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>\n", colour, points);
  }
  svg += fmt::format("<text x=\"{}\" y=\"{}\" fill=\"#1f77b4\">train loss</text>\n", w - 150, top + 12);
  svg += fmt::format("<text x=\"{}\" y=\"{}\" fill=\"#d62728\">valid loss</text>\n", w - 150, top + 28);
  svg += "</svg>\n";
  AtomicWriteFile(file, svg);
}

struct State {
  int64_t step = 0;
  double best_valid_loss = INFINITY;
  int evals_without_improvement = 0;
};

// libtorch keys an optimizer's state by the address of each parameter's
// tensor (torch/optim/serialize.h), and its own serialization writes that
// key and iterates a hash map over it: the bytes would change from run to
// run. The checkpoint stores the state by parameter index instead (one
// parameter group: MakeOptimizer).
std::string OptimizerStateKey(const torch::Tensor& param) { return c10::guts::to_string(param.unsafeGetTensorImpl()); }

void SaveOptimizerState(const torch::optim::AdamW& optimizer, const fs::path& file) {
  const std::vector<torch::Tensor>& params = optimizer.param_groups().at(0).params();
  torch::serialize::OutputArchive archive;
  archive.write("num_params", torch::tensor(static_cast<int64_t>(params.size())));
  for (size_t i = 0; i < params.size(); ++i) {
    const auto it = optimizer.state().find(OptimizerStateKey(params[i]));
    if (it == optimizer.state().end()) continue;  // no step taken with a gradient for it yet
    const auto& s = static_cast<const torch::optim::AdamWParamState&>(*it->second);
    const std::string prefix = "param_" + std::to_string(i) + "_";
    archive.write(prefix + "step", torch::tensor(s.step()));
    archive.write(prefix + "exp_avg", s.exp_avg());
    archive.write(prefix + "exp_avg_sq", s.exp_avg_sq());
    if (s.max_exp_avg_sq().defined()) archive.write(prefix + "max_exp_avg_sq", s.max_exp_avg_sq());
  }
  archive.save_to(file.string());
}

void LoadOptimizerState(const fs::path& file, torch::optim::AdamW* optimizer) {
  const std::vector<torch::Tensor>& params = optimizer->param_groups().at(0).params();
  torch::serialize::InputArchive archive;
  archive.load_from(file.string());
  torch::Tensor count;
  if (!archive.try_read("num_params", count)) {
    throw InputError(Issue{file.string(), "checkpoint", "num_params",
                           "not an optimizer state of this seereach version (no num_params); train into a new --out"});
  }
  if (count.item<int64_t>() != static_cast<int64_t>(params.size())) {
    throw InputError(
        Issue{file.string(), "checkpoint", "num_params",
              fmt::format("holds the state of {} parameters, the model has {}", count.item<int64_t>(), params.size())});
  }
  for (size_t i = 0; i < params.size(); ++i) {
    const std::string prefix = "param_" + std::to_string(i) + "_";
    torch::Tensor step, exp_avg, exp_avg_sq, max_exp_avg_sq;
    if (!archive.try_read(prefix + "step", step)) continue;
    archive.read(prefix + "exp_avg", exp_avg);
    archive.read(prefix + "exp_avg_sq", exp_avg_sq);
    if (!exp_avg.sizes().equals(params[i].sizes()) || !exp_avg_sq.sizes().equals(params[i].sizes())) {
      throw InputError(Issue{file.string(), "checkpoint", prefix + "exp_avg",
                             "its shape differs from the model's parameter " + std::to_string(i)});
    }
    auto state = std::make_unique<torch::optim::AdamWParamState>();
    state->step(step.item<int64_t>());
    state->exp_avg(exp_avg);
    state->exp_avg_sq(exp_avg_sq);
    if (archive.try_read(prefix + "max_exp_avg_sq", max_exp_avg_sq)) state->max_exp_avg_sq(max_exp_avg_sq);
    optimizer->state()[OptimizerStateKey(params[i])] = std::move(state);
  }
}

void SaveCheckpoint(const fs::path& run, PolicyModelImpl& model, torch::optim::AdamW& optimizer, const State& state,
                    const std::string& train_config_text) {
  const fs::path checkpoints = run / "checkpoints";
  const fs::path final_dir = checkpoints / StepName(state.step);
  const fs::path tmp = checkpoints / (".tmp-" + StepName(state.step));
  fs::remove_all(tmp);
  fs::create_directories(tmp / "model");
  fs::create_directories(tmp / "training_state");
  WriteModelConfig(tmp / "model" / "config.json", model.config());
  SavePolicyWeights(model, tmp / "model" / "weights.pt");
  SaveOptimizerState(optimizer, tmp / "training_state" / "optimizer.pt");
  torch::serialize::OutputArchive rng_archive;
  rng_archive.write("cpu_generator", at::detail::getDefaultCPUGenerator().get_state());
  rng_archive.save_to((tmp / "training_state" / "rng.pt").string());
  Json j{{"format", "seereach.training_state"},
         {"format_version", 1},
         {"step", state.step},
         {"best_valid_loss", std::isfinite(state.best_valid_loss) ? Json(state.best_valid_loss) : Json(nullptr)},
         {"evals_without_improvement", state.evals_without_improvement},
         {"train_config", Json::parse(train_config_text)}};
  WriteJsonFile(tmp / "training_state" / "state.json", j);
  fs::remove_all(final_dir);
  fs::rename(tmp, final_dir);
  AtomicWriteFile(checkpoints / "last", StepName(state.step) + "\n");
}

// Loads the newest checkpoint into model/optimizer; refuses one of another
// model or training configuration. Returns false when there is none yet.
bool LoadCheckpoint(const fs::path& run, PolicyModelImpl& model, torch::optim::AdamW& optimizer, State* state,
                    const Json& train_config) {
  const fs::path last = run / "checkpoints" / "last";
  if (!fs::exists(last)) return false;
  const fs::path model_dir = ResolveModelDir(run);
  const fs::path ckpt = model_dir.parent_path();
  const ModelConfig stored = ReadModelConfig(model_dir / "config.json");
  const std::string diff = model.config().FirstDifference(stored);
  if (!diff.empty()) {
    throw InputError(
        Issue{(model_dir / "config.json").string(), "checkpoint", "/" + diff,
              fmt::format("the checkpoint's model has {} = {}, this run's has {}: another model "
                          "configuration (or dataset), refusing to resume",
                          diff, stored.ToJson().at(diff).dump(), model.config().ToJson().at(diff).dump())});
  }
  const fs::path state_file = ckpt / "training_state" / "state.json";
  const Json j = ReadJsonFile(state_file);
  if (j.value("format", "") != "seereach.training_state") {
    throw InputError(Issue{state_file.string(), "checkpoint", "/format", "not a seereach training state"});
  }
  if (j.at("train_config") != train_config) {
    std::string key;
    for (const auto& [k, v] : train_config.items()) {
      if (!j.at("train_config").contains(k) || j.at("train_config").at(k) != v) {
        key = k;
        break;
      }
    }
    throw InputError(Issue{state_file.string(), "checkpoint", "/train_config/" + key,
                           "the run was started with another training configuration ('" + key +
                               "' differs); resume with the same TRAIN.yaml or train into a new --out"});
  }
  LoadPolicyWeights(model, model_dir / "weights.pt");
  LoadOptimizerState(ckpt / "training_state" / "optimizer.pt", &optimizer);
  torch::serialize::InputArchive rng_archive;
  rng_archive.load_from((ckpt / "training_state" / "rng.pt").string());
  torch::Tensor rng_state;
  rng_archive.read("cpu_generator", rng_state);
  at::Generator generator = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(generator.mutex());
  generator.set_state(rng_state);
  state->step = j.at("step").get<int64_t>();
  state->best_valid_loss = j.at("best_valid_loss").is_null() ? INFINITY : j.at("best_valid_loss").get<double>();
  state->evals_without_improvement = j.at("evals_without_improvement").get<int>();
  return true;
}

// ---- Data-parallel ------------------------------------------------------------

class Communicator {
 public:
  explicit Communicator(const DistributedOptions& d) : world_size_(d.world_size) {
    if (world_size_ == 1) return;
    c10d::TCPStoreOptions store_options;
    store_options.port = static_cast<uint16_t>(d.master_port);
    store_options.isServer = d.rank == 0;
    store_options.numWorkers = d.world_size;
    store_options.waitWorkers = true;
    store_options.timeout = std::chrono::seconds(120);
    auto store = c10::make_intrusive<c10d::TCPStore>(d.master_addr, store_options);
    auto options = c10d::ProcessGroupGloo::Options::create(std::chrono::seconds(600));
    // On one machine the ranks talk over loopback; across nodes each binds
    // to the address its own host name resolves to.
    const bool loopback = d.master_addr == "127.0.0.1" || d.master_addr == "localhost";
    options->devices.push_back(loopback ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                        : c10d::ProcessGroupGloo::createDefaultDevice());
    options->threads = 1;
    group_ = c10::make_intrusive<c10d::ProcessGroupGloo>(store, d.rank, d.world_size, options);
  }
  bool active() const { return world_size_ > 1; }
  // Sums `t` over the ranks, in place.
  void SumInPlace(torch::Tensor& t) {
    if (!active()) return;
    std::vector<torch::Tensor> tensors{t};
    group_->allreduce(tensors)->wait();
  }

 private:
  int world_size_;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group_;
};

void AllReduceGradients(Communicator& comm, const std::vector<torch::Tensor>& params) {
  if (!comm.active()) return;
  std::vector<torch::Tensor> grads;
  for (const torch::Tensor& p : params)
    grads.push_back(p.grad().defined() ? p.grad().view(-1) : torch::zeros({p.numel()}));
  torch::Tensor flat = torch::cat(grads);
  comm.SumInPlace(flat);
  int64_t offset = 0;
  for (const torch::Tensor& p : params) {
    const int64_t n = p.numel();
    if (p.grad().defined()) p.mutable_grad().copy_(flat.slice(0, offset, offset + n).view_as(p));
    offset += n;
  }
}

std::vector<torch::Tensor> TrainableParameters(PolicyModelImpl& model) {
  std::vector<torch::Tensor> out;
  for (const torch::Tensor& p : model.parameters()) {
    if (p.requires_grad()) out.push_back(p);
  }
  return out;
}

torch::optim::AdamW MakeOptimizer(const std::vector<torch::Tensor>& params, const TrainConfig& c) {
  return torch::optim::AdamW(params,
                             torch::optim::AdamWOptions(c.lr).betas({c.beta1, c.beta2}).weight_decay(c.weight_decay));
}

}  // namespace

void InitTorchThreads(int threads) {
  torch::set_num_threads(threads);
  // libtorch hands its matrix products to OpenBLAS, which does not follow
  // set_num_threads.
  SetBlasThreads(threads);
  torch::set_num_interop_threads(1);
  at::globalContext().setDeterministicAlgorithms(true, false);
}

std::string TrainSummary::ToText() const {
  std::string text = fmt::format("trained steps {}..{} on {} train samples ({} valid)\n", start_step, steps,
                                 train_samples, valid_samples);
  text +=
      fmt::format("train loss {:.4f} -> {:.4f}, {:.1f} samples/s\n", first_train_loss, last_train_loss, samples_per_s);
  if (!last_eval.is_null()) {
    auto f = [&](const char* key) {
      return last_eval.contains(key) && !last_eval.at(key).is_null()
                 ? fmt::format("{:.3f}", last_eval.at(key).get<double>())
                 : std::string("-");
    };
    text += fmt::format(
        "valid: loss {}, sign acc {} (in band {}, outside {}; majority class {:.3f}), option acc {}, "
        "command rmse {}, gate-E[s] corr {}\n",
        f("loss"), f("sign_acc"), f("sign_acc_in_band"), f("sign_acc_out_band"), valid_majority_share, f("option_acc"),
        f("command_rmse"), f("gate_corr"));
    if (last_eval.contains("sign_balanced_acc") && !last_eval.at("sign_balanced_acc").is_null()) {
      text +=
          fmt::format("valid sign: balanced acc {} (recall helps {}, hurts {}, ambiguous {})\n", f("sign_balanced_acc"),
                      f("sign_recall_helps"), f("sign_recall_hurts"), f("sign_recall_ambiguous"));
    }
  }
  if (sign_class_weights.size() == 3) {
    text += fmt::format("sign classes weighted (helps, hurts, ambiguous) {:.3f}, {:.3f}, {:.3f}\n",
                        sign_class_weights[0], sign_class_weights[1], sign_class_weights[2]);
  }
  if (stopped_early) text += "stopped early (no better valid loss)\n";
  text += "last checkpoint " + last_checkpoint.string();
  return text;
}

TrainSummary Train(const TrainOptions& options) {
  const TrainConfig& config = options.config;
  std::string error;
  if (!config.IsValid(&error)) throw UsageError(error);
  if (!options.distributed.IsValid(&error)) throw UsageError(error);
  const int rank = options.distributed.rank;
  const int world = options.distributed.world_size;
  if (config.batch_size % world != 0) {
    throw UsageError(
        fmt::format("train/batch_size {} must be divisible by the world size {}", config.batch_size, world));
  }
  const fs::path& run = options.out_dir;
  const std::string config_text = config.document.dump();
  // A refused run leaves what is in RUN_DIR untouched.
  const bool ours = fs::is_regular_file(run / "train_config.json");
  // Only rank 0 writes into RUN_DIR; the other ranks only read a checkpoint
  // to resume from, so they skip the checks of what rank 0 may be writing.
  if (rank == 0 && options.resume) {
    if (fs::exists(run) && !fs::is_empty(run) && !ours) {
      throw InputError(Issue{run.string(), "run directory", "",
                             "not a seereach training run (no train_config.json): refusing to resume into it"});
    }
  } else if (rank == 0 && fs::exists(run) && !fs::is_empty(run)) {
    throw UsageError("--out " + run.string() + ": exists and is not empty (pass --resume to continue that run)");
  }

  const DatasetHeader header = ReadDatasetHeader(config.dataset);
  SplitData train = ReadSplit(config.dataset, header, config.train_split);
  SplitData valid = ReadSplit(config.dataset, header, config.valid_split);
  std::vector<std::string> dataset_hashes = {header.config_hash};
  for (const fs::path& extra : config.extra_datasets) {
    const DatasetHeader h = ReadDatasetHeader(extra);
    CheckJoinable(header, config.dataset, h, extra);
    AppendSplit(ReadSplit(extra, h, config.train_split), &train);
    AppendSplit(ReadSplit(extra, h, config.valid_split), &valid);
    dataset_hashes.push_back(h.config_hash);
  }
  const Normalisation norm = ComputeNormalisation(train);
  torch::Tensor sign_class_weights;
  if (config.sign_class_balance > 0.0) {
    const torch::Tensor targets =
        torch::from_blob(const_cast<float*>(train.sign_target.data()), {train.size, 3}, torch::kFloat32);
    sign_class_weights = SignClassWeights(targets, config.sign_class_balance);
  }

  ModelConfig mc;
  mc.variant = config.variant;
  mc.width = config.width;
  mc.image_height = header.height;
  mc.image_width = header.width;
  mc.vocab_size = header.vocab_size;
  mc.action_chunk = header.action_chunk;
  mc.proprio_mean = norm.proprio_mean;
  mc.proprio_std = norm.proprio_std;
  mc.command_scale = norm.command_scale;
  mc.dataset_hash = AggregateDatasetHash(dataset_hashes);
  if (!mc.IsValid(&error)) {
    throw InputError(Issue{config.dataset.string(), "dataset", "", "cannot train on it: " + error});
  }

  torch::manual_seed(config.seed);
  PolicyModel model(mc);
  model->train();
  const std::vector<torch::Tensor> params = TrainableParameters(*model);
  torch::optim::AdamW optimizer = MakeOptimizer(params, config);
  State state;
  if (options.resume && ours && !LoadCheckpoint(run, *model, optimizer, &state, config.document) &&
      ReadJsonFile(run / "train_config.json") != config.document) {
    throw InputError(Issue{(run / "train_config.json").string(), "run directory", "",
                           "the run was started with another training configuration; resume with the same TRAIN.yaml"});
  }
  const bool writer = rank == 0;
  std::vector<MetricRow> curve;
  if (writer) {
    fs::create_directories(run / "checkpoints");
    for (const auto& entry : fs::directory_iterator(run / "checkpoints")) {
      if (entry.path().filename().string().rfind(".tmp-", 0) == 0) fs::remove_all(entry.path());
    }
    WriteJsonFile(run / "train_config.json", config.document);
    for (const Json& r : TruncateMetrics(run, state.step)) {
      if (r.contains("loss") && !r.at("loss").is_null()) {
        curve.push_back(
            MetricRow{r.at("step").get<int64_t>(), r.at("split").get<std::string>(), r.at("loss").get<double>()});
      }
    }
  }
  Communicator comm(options.distributed);

  TrainSummary summary;
  summary.start_step = state.step;
  summary.train_samples = train.size;
  summary.valid_samples = valid.size;
  int64_t counts[3] = {0, 0, 0};
  for (int64_t i = 0; i < valid.size; ++i) {
    const float* t = &valid.sign_target[i * 3];
    counts[std::max_element(t, t + 3) - t]++;
  }
  summary.valid_majority_share = static_cast<double>(*std::max_element(counts, counts + 3)) / valid.size;
  if (sign_class_weights.defined()) {
    for (int c = 0; c < 3; ++c) summary.sign_class_weights.push_back(sign_class_weights[c].item<double>());
  }

  std::ofstream jsonl, csv;
  if (writer) {
    jsonl.open(run / "metrics.jsonl", std::ios::app);
    csv.open(run / "metrics.csv", std::ios::app);
  }
  auto emit = [&](const Json& row) {
    if (!writer) return;
    jsonl << row.dump() << "\n" << std::flush;
    csv << CsvLine(row) << std::flush;
    if (!row.at("loss").is_null()) {
      curve.push_back(
          MetricRow{row.at("step").get<int64_t>(), row.at("split").get<std::string>(), row.at("loss").get<double>()});
    }
  };
  const std::string title =
      fmt::format("{} width {} on {}{}", VariantName(config.variant), config.width, config.dataset.filename().string(),
                  config.extra_datasets.empty() ? "" : fmt::format(" + {} more", config.extra_datasets.size()));
  std::string last_good = state.step > 0 ? (run / "checkpoints" / StepName(state.step)).string() : "none";

  Progress progress("train", static_cast<size_t>(config.steps));
  progress.Advance(static_cast<size_t>(state.step));
  Prefetcher prefetch(train, norm.command_scale, config, rank, world, state.step, config.steps);
  double window_loss = 0;
  int window_steps = 0;
  auto window_start = std::chrono::steady_clock::now();
  auto run_start = window_start;
  const int64_t first_step = state.step;
  bool first_logged = false;
  while (state.step < config.steps) {
    Batch b = prefetch.Next();
    CheckBatchFinite(b, train, config.dataset, last_good);
    const double lr = LearningRate(config, state.step);
    for (auto& group : optimizer.param_groups()) static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    optimizer.zero_grad();
    StepResult r = Forward(*model, config, sign_class_weights, b, comm.active());
    torch::Tensor terms =
        torch::stack({r.terms.total, r.terms.option_ce, r.terms.command_mse, r.terms.sign, r.terms.gate})
            .detach()
            .clone();
    r.terms.total.backward();
    AllReduceGradients(comm, params);
    comm.SumInPlace(terms);
    const double loss = terms[0].item<double>();
    if (!std::isfinite(loss)) {
      throw InputError(Issue{config.dataset.string(), fmt::format("step {}", state.step + 1), "",
                             fmt::format("the loss became non-finite with finite inputs (samples {} ... of the split; "
                                         "lower optimizer/lr); stopped, last good checkpoint: {}",
                                         train.SampleName(b.indices.front()), last_good)});
    }
    if (config.grad_clip > 0) torch::nn::utils::clip_grad_norm_(params, config.grad_clip);
    optimizer.step();
    state.step++;
    progress.Advance();
    window_loss += loss;
    window_steps++;
    if (!first_logged) {
      summary.first_train_loss = loss;
      first_logged = true;
    }
    summary.last_train_loss = loss;
    if (state.step % config.log_every == 0 || state.step == config.steps) {
      const auto now = std::chrono::steady_clock::now();
      const double seconds = std::chrono::duration<double>(now - window_start).count();
      emit(Json{{"step", state.step},
                {"split", "train"},
                {"loss", window_loss / window_steps},
                {"option_ce", terms[1].item<double>()},
                {"command_mse", terms[2].item<double>()},
                {"sign_loss", terms[3].item<double>()},
                {"gate_loss", terms[4].item<double>()},
                {"lr", lr},
                {"samples_per_s", window_steps * config.batch_size / std::max(seconds, 1e-9)}});
      window_loss = 0;
      window_steps = 0;
      window_start = now;
    }
    bool stop = false;
    if (state.step % config.eval_every == 0 || state.step == config.steps) {
      torch::Tensor flag = torch::zeros({1});
      if (writer) {
        const EvalMetrics m = Evaluate(*model, config, sign_class_weights, valid, norm.command_scale);
        Json row = m.ToJson();
        row["step"] = state.step;
        row["split"] = config.valid_split;
        emit(row);
        summary.last_eval = row;
        if (m.loss < state.best_valid_loss) {
          state.best_valid_loss = m.loss;
          state.evals_without_improvement = 0;
        } else {
          state.evals_without_improvement++;
        }
        if (config.early_stopping_patience > 0 && state.evals_without_improvement >= config.early_stopping_patience) {
          flag.fill_(1.0);
        }
        WriteCurve(run / "curve.svg", curve, title);
      }
      comm.SumInPlace(flag);
      stop = flag.item<float>() > 0;
    }
    if (writer && (state.step % config.checkpoint_every == 0 || state.step == config.steps || stop)) {
      SaveCheckpoint(run, *model, optimizer, state, config_text);
      last_good = (run / "checkpoints" / StepName(state.step)).string();
    }
    if (stop) {
      summary.stopped_early = true;
      break;
    }
  }
  progress.Finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
  summary.samples_per_s = (state.step - first_step) * config.batch_size / std::max(seconds, 1e-9);
  summary.steps = state.step;
  summary.last_checkpoint = run / "checkpoints" / StepName(state.step);
  if (writer) WriteCurve(run / "curve.svg", curve, title);
  return summary;
}

std::vector<BenchRow> RunTrainBench(const BenchOptions& options) {
  std::vector<BenchRow> rows;
  for (double width : options.widths) {
    ModelConfig mc;
    mc.width = width;
    mc.image_height = options.image_size;
    mc.image_width = options.image_size;
    mc.vocab_size = 32;
    mc.action_chunk = options.action_chunk;
    torch::manual_seed(1);
    PolicyModel model(mc);
    TrainConfig tc;
    tc.width = width;
    const std::vector<torch::Tensor> params = TrainableParameters(*model);
    torch::optim::AdamW optimizer = MakeOptimizer(params, tc);
    const int n = options.batch_size, k = options.action_chunk;
    Batch b;
    b.rgbd = torch::rand({n, 4, options.image_size, options.image_size});
    b.instruction = torch::randint(1, 32, {n, kInstructionLength}, torch::kInt64);
    b.proprio = torch::randn({n, kProprioSize});
    b.ticks_per_sample = TicksPerSample(tc, k);
    const int64_t tick_rows = static_cast<int64_t>(n) * b.ticks_per_sample;
    b.fast_proprio = torch::randn({tick_rows, kProprioSize});
    b.option = torch::randint(0, 8, {tick_rows}, torch::kInt64);
    b.actions_normalised = torch::randn({tick_rows, 6 * k});
    b.action_mask = torch::ones({tick_rows, k});
    b.sign_target = torch::softmax(torch::randn({n, 3}), 1);
    b.gate_target = b.sign_target.select(1, 0) - b.sign_target.select(1, 1);
    b.visible_fraction = torch::rand({n});
    b.indices.assign(n, 0);
    b.global_size = n;
    auto step = [&] {
      optimizer.zero_grad();
      StepResult r = Forward(*model, tc, torch::Tensor(), b, false);
      r.terms.total.backward();
      torch::nn::utils::clip_grad_norm_(params, 1.0);
      optimizer.step();
    };
    step();  // warm-up
    std::vector<double> rates;
    for (int rep = 0; rep < options.repeats; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      for (int s = 0; s < options.steps; ++s) step();
      const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      rates.push_back(options.steps * n / sec);
    }
    std::sort(rates.begin(), rates.end());
    BenchRow row;
    row.width = width;
    row.samples_per_s = rates[rates.size() / 2];
    row.step_ms = 1000.0 * n / row.samples_per_s;
    const ParameterCounts pc = CountParameters(*model);
    const MacCounts macs = CountMacs(mc);
    row.slow_params = pc.slow;
    row.fast_params = pc.fast;
    row.slow_macs = macs.slow;
    row.fast_macs = macs.fast;
    rows.push_back(row);
  }
  return rows;
}

}  // namespace seereach::trainer
