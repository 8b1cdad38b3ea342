#pragma once
// Logging: a thin layer over spdlog so every stage logs the same way, to
// stderr, with the level chosen by --log-level.

#include <string>

#include <spdlog/spdlog.h>

namespace seereach {

// Accepts trace, debug, info, warn, error, off. Returns false for others.
bool SetLogLevel(const std::string& level);
void InitLogging();

}  // namespace seereach

#define SEEREACH_LOG_DEBUG(...) ::spdlog::debug(__VA_ARGS__)
#define SEEREACH_LOG_INFO(...) ::spdlog::info(__VA_ARGS__)
#define SEEREACH_LOG_WARN(...) ::spdlog::warn(__VA_ARGS__)
#define SEEREACH_LOG_ERROR(...) ::spdlog::error(__VA_ARGS__)
