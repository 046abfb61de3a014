// Measured kernel choices for one device, kept across processes in the manner of CLBlast's
// tuning database: <cache dir>/tuning/<device>-<hash>.json (the hash covers the device name,
// platform and driver version). Each entry records the hash of its kernel family's source and
// is ignored once that source changes, so an edited kernel is measured again.
//
// Tables measured on the project's own machines are committed under kernels/tuning/ and
// embedded into the binary; they are the defaults for devices of the same name and driver
// version (source hash not required: a table is a starting point, and a new measurement
// replaces it in the cache).
#pragma once

#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>

namespace waft {

struct DeviceInfo;

class TuningDb {
 public:
  // cache_dir "" keeps choices in memory only.
  TuningDb(const DeviceInfo& info, std::string cache_dir);

  // The stored value for (family, key), e.g. ("gemm", "n=1152 k=384"): from this process, the
  // cache file (matching source) or an embedded table.
  std::optional<nlohmann::json> find(const std::string& family, const std::string& key);
  // Stores a measured value and rewrites the cache file (merged with what other processes
  // stored meanwhile, written atomically).
  void store(const std::string& family, const std::string& key, const nlohmann::json& value);
  // Held by a tuner while it measures: one tuner at a time per device and process.
  std::recursive_mutex& measuring() { return measuring_; }

  // Every entry valid for the current sources: {"<family> <key>": value}.
  nlohmann::json entries();
  const std::string& path() const { return path_; }
  // "device name | driver version": the table key, also written into the file.
  const std::string& device_key() const { return device_key_; }

 private:
  nlohmann::json load_file() const;

  std::string device_key_, path_;
  nlohmann::json entries_ = nlohmann::json::object();   // "<family> <key>" -> {source, value}
  nlohmann::json embedded_ = nlohmann::json::object();  // "<family> <key>" -> value
  std::set<std::string> measured_here_;                 // keys this process measured
  bool force_ = false;                                  // WAFT_TUNE=force
  std::mutex mutex_;
  std::recursive_mutex measuring_;
};

// One stored choice in words: "6x64 (7.18 ms; heuristic 8x32 7.71 ms)".
std::string describe_choice(const nlohmann::json& value);

// FNV-1a of a kernel family's source (with common.cl): the validity stamp of stored entries.
std::string kernel_source_hash(const std::string& family);

// The embedded tables of kernels/tuning/*.json (generated at build time).
struct EmbeddedTuningTable {
  const char* name;
  const char* json;
};
const std::vector<EmbeddedTuningTable>& embedded_tuning_tables();

}  // namespace waft
