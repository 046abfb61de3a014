// Measured kernel choices for one device, kept across processes in the manner of CLBlast's
// tuning database: <cache dir>/tuning/<device>-<hash>.json (the hash covers the device name,
// platform, driver version and the hardware figures below). Each entry records the hash of its
// kernel family's source and is ignored once that source changes, so an edited kernel is
// measured again; and the heuristic it was measured against, ignored where the tuner's
// heuristic has changed since (find()'s `heuristic`).
//
// Tables measured on the project's own machines are committed under kernels/tuning/ and
// embedded into the binary; they are the defaults for devices of the same name, driver version
// and, where the table records them, hardware figures (source hash not required: a table is a
// starting point, and a new measurement replaces it in the cache). The hardware figures are
// there because a name is not always a CPU: PoCL names a Zen 1 and a Zen 3 virtual machine
// alike ("pthread-haswell-AMD EPYC"), and their best blockings differ.
#pragma once

#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>

namespace waft {

struct DeviceInfo;
struct Tuning;

class TuningDb {
 public:
  // cache_dir "" keeps choices in memory only.
  TuningDb(const DeviceInfo& info, std::string cache_dir);

  // The stored value for (family, key), e.g. ("gemm", "n=1152 k=384"): from this process, the
  // cache file (matching source) or an embedded table. With `heuristic` (the name the tuner
  // stores as the value's "heuristic", e.g. "6x16"), a value measured against another heuristic
  // is not found: the tuner keeps the heuristic unless a candidate beats it by a margin, so a
  // choice made against an older heuristic is measured again (an engine update that changes a
  // heuristic, as 4x16 -> 6x16 for the AVX2 attention, reaches caches filled before it).
  std::optional<nlohmann::json> find(const std::string& family, const std::string& key,
                                     const std::string& heuristic = std::string());
  // Stores a measured value and rewrites the cache file (merged with what other processes
  // stored meanwhile, written atomically).
  void store(const std::string& family, const std::string& key, const nlohmann::json& value);
  // Held by a tuner while it measures: one tuner at a time per device and process.
  std::recursive_mutex& measuring() { return measuring_; }
  // First-use measuring within a time budget (tune_budget_seconds(), read when the device
  // opens; kept per device object, of which a process normally has one): whether a tuner may
  // start measuring `what` ("gemm n=48 k=96") with `candidates` candidates, judged from the
  // seconds a candidate has taken so far (the first measurement always starts, unless the budget
  // is 0). When it may not, says so on stderr once, returns false, and refuses every later
  // request: the tuners keep their heuristics, unstored, and a later process measures them.
  bool budget_allows(const std::string& what, size_t candidates);
  // What a measurement of `candidates` candidates took, charged to the budget.
  void charge(double seconds, size_t candidates);

  // Every entry valid for the current sources: {"<family> <key>": value}; with `current`, only
  // those measured against its heuristics (Tuning::heuristic_name), as find() answers them for
  // a graph of that Tuning.
  nlohmann::json entries(const Tuning* current = nullptr);
  const std::string& path() const { return path_; }
  // "device name | platform | driver version": the table key, also written into the file.
  const std::string& device_key() const { return device_key_; }
  // "2 compute units, 32768 KiB cache": also written into the file.
  const std::string& hardware() const { return hardware_; }

 private:
  nlohmann::json load_file() const;

  std::string device_key_, hardware_, path_;
  nlohmann::json entries_ = nlohmann::json::object();   // "<family> <key>" -> {source, value}
  nlohmann::json embedded_ = nlohmann::json::object();  // "<family> <key>" -> value
  std::set<std::string> measured_here_;                 // keys this process measured
  bool force_ = false;                                  // WAFT_TUNE=force
  double budget_s_ = -1;                                // WAFT_TUNE_BUDGET; < 0: none
  double spent_s_ = 0;                                  // measuring in this process
  size_t charged_candidates_ = 0;
  bool budget_spent_ = false;  // refused once (and said so): refuses from then on
  std::mutex mutex_;
  std::recursive_mutex measuring_;
};

// What the tuning key records of a device beyond its name: its compute units and its global
// memory cache (a CPU's last-level cache, as the driver reports it).
std::string device_hardware(const DeviceInfo& info);

// Whether a stored table (its "device" and, when present, "hardware") is for this device. A
// table without "hardware" (written before it was recorded) matches on the device key alone.
bool tuning_table_matches(const nlohmann::json& table, const std::string& device_key,
                          const std::string& hardware);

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
