// elbowd's live web view (docs/live-view.md): an HTTP server (libmicrohttpd, one thread per
// connection) that serves the page, the output rows as Server-Sent Events, a JSON status and a
// token-protected re-zero.
//
//   writer thread --publish()--> HttpRing (SPSC, drops counted) --> distributor thread
//   distributor: formats each row once as the output's JSON line, keeps the status (state, zero
//   pose, axes, range of motion), and fans the line out into one SPSC ring per /events client
//   (drop the newest when that client's ring is full, counted per client).
//   connection threads (libmicrohttpd): each /events client reads only its own ring.
//
// Nothing here is on the tick's path: the tick hands its record to the writer as before, and the
// writer's publish() is a non-blocking ring push and an eventfd write. A stalled client fills its own
// ring and its socket, and loses rows; no other thread waits for it.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <pthread.h>

#include <vector>

#include "elbowcal/firmware/spsc_ring.hpp"
#include "elbowcal/range_of_motion.hpp"
#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/tracker_types.hpp"

struct MHD_Daemon;
struct MHD_Connection;

namespace elbowcal::firmware {

struct SharedStatus;

/// "PORT" or "ADDR:PORT" (IPv4). A bare port means 127.0.0.1. Returns "" when valid, else why not.
/// loopback: the address is in 127.0.0.0/8.
std::string parse_http_address(const std::string& text, std::string& address, uint16_t& port, bool& loopback);
/// "" when `token` may protect POST /rezero (12..128 characters of A-Z a-z 0-9 . _ ~ -), else why not.
std::string check_http_token(const std::string& token);

struct HttpOptions {
  std::string address = "127.0.0.1";  ///< IPv4 address to listen on
  uint16_t port = 0;                   ///< TCP port (0: any free port, tests)
  int max_clients = 4;                 ///< /events streams at once; more get 503
  std::string token;                   ///< POST /rezero needs it ("" = re-zero disabled)
  std::string web_dir;                 ///< the page's files ("" = search the default places)
  bool full_precision = false;         ///< the events' numbers in shortest round-trip form
  std::string board_kind;              ///< "simulated" or "linux", shown in /status
};

/// One output row on its way from the writer to the distributor.
struct HttpRow {
  TrackerOutput output;
  bool rezeroed = false;
};
using HttpRing = SpscRing<HttpRow, 256>;

/// One formatted event line for one client.
struct EventLine {
  static constexpr std::size_t kCapacity = 1024;  ///< far above the longest JSON row (~450 bytes)
  uint32_t size = 0;
  std::array<char, kCapacity> text{};
};
/// 1.28 s of rows per client before its rows are dropped (the socket's send buffer holds more).
using ClientRing = SpscRing<EventLine, 128>;

/// The places elbowd looks for the page's files, in order: [output] http_web_dir if set, then
/// <elbowd's dir>/../share/elbowcal/web (installed), then <elbowd's dir>/web (the build tree).
std::vector<std::string> web_dir_candidates(const std::string& configured);

class HttpServer {
 public:
  HttpServer(const HttpOptions& options, SharedStatus& status);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// Loads the page's files and starts listening. False with error (naming address, port, path).
  bool start(std::string& error);
  /// Ends every stream, stops the threads. Idempotent.
  void stop();
  /// Writer thread: hands one row over. Never blocks; a full ring drops and counts.
  void publish(const TrackerOutput& output, bool rezeroed);

  uint16_t port() const { return bound_port_; }
  /// One line for elbowd's exit summary.
  std::string summary_line() const;

  // Counters, readable from any thread.
  uint64_t ring_dropped() const { return ring_.dropped_total_producer(); }
  uint64_t client_dropped_total() const { return client_dropped_total_.load(std::memory_order_relaxed); }
  uint64_t clients_served() const { return clients_served_.load(std::memory_order_relaxed); }
  uint64_t clients_refused() const { return clients_refused_.load(std::memory_order_relaxed); }

  static constexpr int kMaxClientsLimit = 16;

 private:
  struct Slot;
  struct Stream;
  struct Snapshot;

  static void* distributor_trampoline(void* self);
  void distribute();
  void handle_row(const HttpRow& row);
  std::string status_json() const;
  std::string history_json() const;
  bool load_page(std::string& error);

  friend struct HttpCallbacks;  ///< the libmicrohttpd callbacks (http_server.cpp)

  HttpOptions options_;
  SharedStatus& status_;
  HttpRing ring_;
  int ring_wake_fd_ = -1;
  std::atomic<bool> stopping_{false};
  pthread_t distributor_thread_{};
  bool distributor_thread_ok_ = false;
  MHD_Daemon* daemon_ = nullptr;
  uint16_t bound_port_ = 0;
  std::vector<std::unique_ptr<Slot>> slots_;
  std::unique_ptr<recording::OutputCsvWriter> formatter_;  ///< distributor thread only

  struct PageFile {
    std::string url;
    std::string content_type;
    std::string body;
  };
  std::vector<PageFile> page_;
  std::string web_dir_used_;

  mutable std::mutex snapshot_mutex_;  ///< distributor vs /status handlers (never the tick)
  std::unique_ptr<Snapshot> snapshot_;

  std::atomic<uint64_t> client_dropped_total_{0};
  std::atomic<uint64_t> clients_served_{0};
  std::atomic<uint64_t> clients_refused_{0};
  std::atomic<uint64_t> rezero_requests_{0};
  std::atomic<uint64_t> rezero_refused_{0};
};

}  // namespace elbowcal::firmware
