#include "elbowcal/firmware/http_server.hpp"

#include <arpa/inet.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "elbowcal/firmware/daemon.hpp"
#include "elbowcal/recording/json_object.hpp"
#include "elbowcal/recording/rom_report.hpp"

namespace elbowcal::firmware {

namespace {

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void wake(int fd) {
  if (fd < 0) return;
  const uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(fd, &one, sizeof one);
}

void drain_eventfd(int fd) {
  uint64_t count = 0;
  [[maybe_unused]] const ssize_t n = ::read(fd, &count, sizeof count);
}

/// Waits up to timeout_ms for the eventfd, then clears it.
void wait_eventfd(int fd, int timeout_ms) {
  pollfd pfd{fd, POLLIN, 0};
  if (::poll(&pfd, 1, timeout_ms) > 0) drain_eventfd(fd);
}

// Connection threads block only in their own stream's wait; their stacks are small because with
// mlockall(MCL_FUTURE) every stack is resident.
constexpr size_t kHttpThreadStackBytes = 256 * 1024;
constexpr unsigned kConnectionTimeout_s = 60;      ///< no progress for this long: closed
constexpr size_t kConnectionMemoryBytes = 16 * 1024;  ///< request line + headers at most (else 4xx)
constexpr int kExtraConnections = 8;               ///< page, status and re-zero requests beside the streams
constexpr int kStreamSendBufferBytes = 32 * 1024;  ///< a stalled client's backlog in the kernel stays small
constexpr int64_t kKeepaliveNs = 5'000'000'000;    ///< a comment line when no row came for this long
constexpr uint64_t kMaxPageFileBytes = 1 << 20;
constexpr uint64_t kHistoryEveryRows = 50;         ///< /history: one point per 0.5 s
constexpr std::size_t kHistoryPoints = 600;        ///< /history: the last 5 min

const char* state_hint(TrackerState s) {
  switch (s) {
    case TrackerState::zeroing: return "hold still";
    case TrackerState::calibrating: return "move your arm";
    case TrackerState::tracking: return "tracking";
  }
  return "";
}

std::string content_type_for(const std::string& name) {
  auto ends = [&](const char* ext) {
    const std::size_t n = std::strlen(ext);
    return name.size() >= n && name.compare(name.size() - n, n, ext) == 0;
  };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".css")) return "text/css; charset=utf-8";
  if (ends(".js")) return "text/javascript; charset=utf-8";
  if (ends(".svg")) return "image/svg+xml";
  if (ends(".png")) return "image/png";
  return "";
}

bool constant_time_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;  // the length is no secret worth hiding
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

std::string peer_of(MHD_Connection* connection) {
  const MHD_ConnectionInfo* info = MHD_get_connection_info(connection, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
  if (info == nullptr || info->client_addr == nullptr || info->client_addr->sa_family != AF_INET) return "?";
  sockaddr_in a{};
  std::memcpy(&a, info->client_addr, sizeof a);
  char text[INET_ADDRSTRLEN] = "?";
  inet_ntop(AF_INET, &a.sin_addr, text, sizeof text);
  std::string s(text);
  s += ':';
  s += std::to_string(ntohs(a.sin_port));
  return s;
}

MHD_Result http_access(void* cls, MHD_Connection* connection, const char* url, const char* method,
                       const char* version, const char* upload_data, size_t* upload_data_size, void** con_cls);

}  // namespace

// ------------------------------------------------------------------------------------------------
// Address and token checks (config and command line)

std::string parse_http_address(const std::string& text, std::string& address, uint16_t& port, bool& loopback) {
  const auto colon = text.rfind(':');
  const std::string port_text = colon == std::string::npos ? text : text.substr(colon + 1);
  const std::string addr_text = colon == std::string::npos ? std::string("127.0.0.1") : text.substr(0, colon);
  if (port_text.empty() || port_text.size() > 5 || port_text.find_first_not_of("0123456789") != std::string::npos)
    return "needs PORT or ADDR:PORT with an IPv4 address, e.g. 8080 or 127.0.0.1:8080";
  const long p = std::strtol(port_text.c_str(), nullptr, 10);
  if (p < 1 || p > 65535) return "the port must be in [1, 65535]";
  in_addr parsed{};
  if (inet_pton(AF_INET, addr_text.c_str(), &parsed) != 1) {
    std::string why("\"");
    why += addr_text;
    why += "\" is not an IPv4 address (PORT or ADDR:PORT, e.g. 127.0.0.1:8080)";
    return why;
  }
  address = addr_text;
  port = static_cast<uint16_t>(p);
  loopback = (ntohl(parsed.s_addr) >> 24) == 127;
  return "";
}

std::string check_http_token(const std::string& token) {
  if (token.size() < 12 || token.size() > 128) return "must be 12 to 128 characters long";
  for (const char c : token) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '~' || c == '-';
    if (!ok) return "may hold only A-Z a-z 0-9 . _ ~ - (it is sent in an HTTP header)";
  }
  return "";
}

std::vector<std::string> web_dir_candidates(const std::string& configured) {
  if (!configured.empty()) return {configured};
  std::vector<std::string> dirs;
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    dirs.push_back((exe.parent_path() / ".." / "share" / "elbowcal" / "web").lexically_normal().string());
    dirs.push_back((exe.parent_path() / "web").string());
  }
  return dirs;
}

// ------------------------------------------------------------------------------------------------
// State shared between the distributor, the connection threads and /status

/// One /events client's place. Its ring has one producer (the distributor) and one consumer (the
/// connection thread). Hand-over: a connection claims a free slot (free -> claimed), empties the
/// ring and goes active; the distributor pushes only to active slots; a closing connection marks
/// it closing and the distributor, which is then certainly done pushing, frees it.
struct HttpServer::Slot {
  enum : int { kFree = 0, kClaimed, kActive, kClosing };
  std::atomic<int> state{kFree};
  ClientRing ring;
  int wake_fd = -1;
  std::atomic<uint32_t> decimation{1};  ///< every n-th row (set before active)
  uint32_t phase = 0;                   ///< distributor only
  std::atomic<uint64_t> sent{0};        ///< rows queued for this client (distributor; since construction)
  std::atomic<uint64_t> dropped{0};     ///< rows lost to a full ring (distributor; since construction)
  std::mutex meta_mutex;                ///< the fields below: claimer vs /status
  std::string peer;
  uint64_t sent_base = 0;
  uint64_t dropped_base = 0;
  double rate_hz = 100.0;
};

/// One /events connection's reader state (its connection thread only).
struct HttpServer::Stream {
  HttpServer* server = nullptr;
  Slot* slot = nullptr;
  std::string pending;
  std::size_t offset = 0;
  int64_t last_data_ns = 0;
  uint64_t dropped_reported = 0;
  int socket_fd = -1;  ///< the client's socket: watched for its hang-up while waiting for rows
};

struct HttpServer::Snapshot {
  bool have_row = false;
  std::string row_json;               ///< the newest row, as sent on /events
  TrackerOutput last;
  uint64_t rows = 0;
  bool zero_pose_taken = false;
  double zero_pose_t_s = 0.0;         ///< t of the first row after the (latest) zero pose
  bool tracking_reached = false;
  double tracking_t_s = 0.0;          ///< first row in state tracking
  TrackerState previous = TrackerState::zeroing;
  /// The axes every kHistoryEveryRows rows, the newest kHistoryPoints (a circular buffer): /history,
  /// so a page opened late still shows them converging.
  struct AxisPoint {
    double t_s = 0.0;
    bool valid = false;
    Vec3 axis1 = Vec3::Zero();
    Vec3 axis2 = Vec3::Zero();
  };
  std::vector<AxisPoint> history = std::vector<AxisPoint>(kHistoryPoints);
  std::size_t history_next = 0;   ///< next slot to write
  std::size_t history_size = 0;   ///< points held
  /// The session's range of motion from the rows this server got (the same definition as elbowd's
  /// end-of-session summary; 2 x 288 KB of histogram, allocated once).
  std::unique_ptr<RangeOfMotion> rom = std::make_unique<RangeOfMotion>();
};

// ------------------------------------------------------------------------------------------------

HttpServer::HttpServer(const HttpOptions& options, SharedStatus& status)
    : options_(options), status_(status), snapshot_(std::make_unique<Snapshot>()) {
  if (options_.max_clients < 1) options_.max_clients = 1;
  if (options_.max_clients > kMaxClientsLimit) options_.max_clients = kMaxClientsLimit;
}

HttpServer::~HttpServer() {
  stop();
  for (auto& s : slots_)
    if (s->wake_fd >= 0) ::close(s->wake_fd);
  if (ring_wake_fd_ >= 0) ::close(ring_wake_fd_);
}

bool HttpServer::load_page(std::string& error) {
  const std::vector<std::string> dirs = web_dir_candidates(options_.web_dir);
  for (const std::string& dir : dirs) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(std::filesystem::path(dir) / "index.html", ec)) continue;
    for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      const std::string type = content_type_for(name);
      if (type.empty() || !entry.is_regular_file(ec) || entry.file_size(ec) > kMaxPageFileBytes) continue;
      std::ifstream in(entry.path(), std::ios::binary);
      std::ostringstream body;
      body << in.rdbuf();
      if (!in && !in.eof()) {
        error = "cannot read the page file " + entry.path().string();
        return false;
      }
      page_.push_back({"/" + name, type, body.str()});
    }
    web_dir_used_ = dir;
    return true;
  }
  error = "the live view's page (index.html) is in none of:";
  for (const std::string& d : dirs) {
    error += ' ';
    error += d;
  }
  error += "; set [output] http_web_dir";
  return false;
}

bool HttpServer::start(std::string& error) {
  if (!load_page(error)) return false;
  ring_wake_fd_ = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (ring_wake_fd_ < 0) {
    error = std::string("http: eventfd: ") + std::strerror(errno);
    return false;
  }
  for (int i = 0; i < options_.max_clients; ++i) {
    auto slot = std::make_unique<Slot>();
    slot->wake_fd = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
    if (slot->wake_fd < 0) {
      error = std::string("http: eventfd: ") + std::strerror(errno);
      return false;
    }
    slots_.push_back(std::move(slot));
  }
  recording::OutputPrecision precision;
  if (options_.full_precision) precision = {-1, -1, -1};
  formatter_ = std::make_unique<recording::OutputCsvWriter>(nullptr, recording::OutputFormat::json_lines, precision);

  // The listening socket is ours, so a failure says exactly why (in use, not permitted, ...).
  std::string where(options_.address);
  where += ':';
  where += std::to_string(options_.port);
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    error = std::string("http: socket: ") + std::strerror(errno);
    return false;
  }
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(options_.port);
  if (inet_pton(AF_INET, options_.address.c_str(), &addr.sin_addr) != 1) {
    ::close(fd);
    error = "http: \"" + options_.address + "\" is not an IPv4 address";
    return false;
  }
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0 || ::listen(fd, 16) != 0) {
    const int err = errno;
    ::close(fd);
    error = "http: cannot listen on " + where + ": " + std::strerror(err);
    if (err == EPERM || err == EACCES)
      error += " (under systemd the unit must allow the port: SocketBindAllow=tcp:PORT in a drop-in; docs/firmware.md)";
    return false;
  }
  socklen_t len = sizeof addr;
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) bound_port_ = ntohs(addr.sin_port);

  const unsigned flags = MHD_USE_THREAD_PER_CONNECTION | MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_POLL;
  daemon_ = MHD_start_daemon(
      flags, 0, nullptr, nullptr, &http_access, this,
      MHD_OPTION_LISTEN_SOCKET, fd,
      MHD_OPTION_CONNECTION_LIMIT, static_cast<unsigned>(options_.max_clients + kExtraConnections),
      MHD_OPTION_CONNECTION_TIMEOUT, kConnectionTimeout_s,
      MHD_OPTION_CONNECTION_MEMORY_LIMIT, kConnectionMemoryBytes,
      MHD_OPTION_THREAD_STACK_SIZE, kHttpThreadStackBytes,
      MHD_OPTION_STRICT_FOR_CLIENT, 1,  // a malformed request gets 400, not a guess
      MHD_OPTION_END);
  if (daemon_ == nullptr) {
    ::close(fd);
    error = "http: libmicrohttpd could not start on " + where;
    return false;
  }

  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, kHttpThreadStackBytes);
  distributor_thread_ok_ =
      pthread_create(&distributor_thread_, &attr, &HttpServer::distributor_trampoline, this) == 0;
  pthread_attr_destroy(&attr);
  if (!distributor_thread_ok_) {
    error = "http: cannot start the distributor thread";
    stop();
    return false;
  }
  pthread_setname_np(distributor_thread_, "elbowd-http");
  return true;
}

void* HttpServer::distributor_trampoline(void* self) {
  static_cast<HttpServer*>(self)->distribute();
  return nullptr;
}

void HttpServer::stop() {
  if (stopping_.exchange(true)) return;
  for (auto& s : slots_) wake(s->wake_fd);
  if (daemon_ != nullptr) {
    MHD_stop_daemon(daemon_);  // joins the connection threads; their streams end within one wait
    daemon_ = nullptr;
  }
  wake(ring_wake_fd_);
  if (distributor_thread_ok_) {
    pthread_join(distributor_thread_, nullptr);
    distributor_thread_ok_ = false;
  }
}

void HttpServer::publish(const TrackerOutput& output, bool rezeroed) {
  HttpRow row;
  row.output = output;
  row.rezeroed = rezeroed;
  if (ring_.push(row)) wake(ring_wake_fd_);  // a full ring counts the drop itself
}

// ------------------------------------------------------------------------------------------------
// Distributor thread

void HttpServer::distribute() {
  HttpRow row;
  while (!stopping_.load(std::memory_order_acquire)) {
    wait_eventfd(ring_wake_fd_, 100);
    while (ring_.pop(row)) handle_row(row);
    for (auto& s : slots_) {
      int closing = Slot::kClosing;
      s->state.compare_exchange_strong(closing, Slot::kFree, std::memory_order_acq_rel);
    }
  }
}

void HttpServer::handle_row(const HttpRow& row) {
  const recording::OutputRecord record = recording::make_output_record(row.output);
  std::string_view line = formatter_->format(record);
  if (!line.empty() && line.back() == '\n') line.remove_suffix(1);
  {
    std::lock_guard<std::mutex> lock(snapshot_mutex_);
    Snapshot& s = *snapshot_;
    s.row_json.assign(line.data(), line.size());
    s.last = row.output;
    s.have_row = true;
    ++s.rows;
    if (row.output.state != TrackerState::zeroing && (s.previous == TrackerState::zeroing || !s.zero_pose_taken)) {
      s.zero_pose_taken = true;
      s.zero_pose_t_s = row.output.t_s;
    }
    if (row.output.state == TrackerState::tracking && !s.tracking_reached) {
      s.tracking_reached = true;
      s.tracking_t_s = row.output.t_s;
    }
    s.previous = row.output.state;
    s.rom->add(row.output, kTickStep_s);
    if (s.rows % kHistoryEveryRows == 1) {
      Snapshot::AxisPoint& p = s.history[s.history_next];
      p.t_s = row.output.t_s;
      p.valid = row.output.axes_valid;
      p.axis1 = row.output.flexion_axis_upper;
      p.axis2 = row.output.pronation_axis_fore;
      s.history_next = (s.history_next + 1) % s.history.size();
      s.history_size = std::min(s.history_size + 1, s.history.size());
    }
  }
  if (line.size() > EventLine::kCapacity) return;  // cannot happen (the row is far shorter); never cut a row
  EventLine event;
  event.size = static_cast<uint32_t>(line.size());
  std::memcpy(event.text.data(), line.data(), line.size());
  for (auto& slot : slots_) {
    if (slot->state.load(std::memory_order_acquire) != Slot::kActive) continue;
    const uint32_t every = slot->decimation.load(std::memory_order_relaxed);
    if (slot->phase++ % every != 0) continue;
    if (slot->ring.push(event)) {
      slot->sent.store(slot->sent.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      wake(slot->wake_fd);
    } else {
      slot->dropped.store(slot->dropped.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      client_dropped_total_.fetch_add(1, std::memory_order_relaxed);
    }
  }
}

// ------------------------------------------------------------------------------------------------
// /status

std::string HttpServer::status_json() const {
  recording::JsonObject j;
  j.string("board", options_.board_kind);
  {
    std::lock_guard<std::mutex> lock(snapshot_mutex_);
    const Snapshot& s = *snapshot_;
    const TrackerOutput& o = s.last;
    j.integer("rows", s.rows);
    j.number_or_null("t_s", s.have_row, o.t_s);
    j.string("state", to_string(o.state));
    j.string("state_hint", state_hint(o.state));
    j.number_or_null("quality", s.have_row, o.quality);
    j.string("hold", to_string(o.hold));
    j.raw("row", s.have_row ? s.row_json : std::string("null"));
    recording::JsonObject zero;
    zero.boolean("taken", s.zero_pose_taken);
    zero.number_or_null("t_s", s.zero_pose_taken, s.zero_pose_t_s);
    zero.integer("rezeros", status_.rezeros.load(std::memory_order_relaxed));
    j.raw("zero_pose", zero.done());
    recording::JsonObject axes;
    axes.boolean("valid", o.axes_valid);
    axes.boolean("converged", o.state == TrackerState::tracking);
    axes.number_or_null("tracking_since_t_s", s.tracking_reached, s.tracking_t_s);
    axes.vec("flexion_axis_upper", o.axes_valid, o.flexion_axis_upper);
    axes.vec("pronation_axis_fore", o.axes_valid, o.pronation_axis_fore);
    j.raw("axes", axes.done());
    j.raw("range_of_motion", recording::rom_json(s.rom->summary()));
  }
  recording::JsonObject drops;
  drops.integer("acquisition_ring", status_.acq_dropped.load(std::memory_order_relaxed));
  drops.integer("output_ring", status_.out_dropped.load(std::memory_order_relaxed));
  drops.integer("missed_ticks", status_.missed_ticks.load(std::memory_order_relaxed));
  drops.integer("http_ring", ring_dropped());
  drops.integer("clients", client_dropped_total());
  j.raw("drops", drops.done());
  recording::JsonObject clients;
  std::string streams = "[";
  int connected = 0;
  for (const auto& slot : slots_) {
    if (slot->state.load(std::memory_order_acquire) != Slot::kActive) continue;
    std::lock_guard<std::mutex> lock(slot->meta_mutex);
    recording::JsonObject c;
    c.string("peer", slot->peer);
    c.number("rate_hz", slot->rate_hz);
    c.integer("sent_rows", slot->sent.load(std::memory_order_relaxed) - slot->sent_base);
    c.integer("dropped_rows", slot->dropped.load(std::memory_order_relaxed) - slot->dropped_base);
    if (connected++) streams += ',';
    streams += c.done();
  }
  streams += ']';
  clients.integer("connected", static_cast<uint64_t>(connected));
  clients.integer("max", static_cast<uint64_t>(options_.max_clients));
  clients.integer("served", clients_served());
  clients.integer("refused", clients_refused());
  clients.raw("streams", streams);
  j.raw("clients", clients.done());
  recording::JsonObject counters;
  counters.integer("ticks", status_.ticks.load(std::memory_order_relaxed));
  counters.integer("outputs", status_.outputs.load(std::memory_order_relaxed));
  j.raw("counters", counters.done());
  recording::JsonObject rezero;
  rezero.boolean("enabled", !options_.token.empty());
  rezero.integer("requested", rezero_requests_.load(std::memory_order_relaxed));
  rezero.integer("refused", rezero_refused_.load(std::memory_order_relaxed));
  j.raw("rezero", rezero.done());
  return j.done();
}

std::string HttpServer::history_json() const {
  std::string out("{\"period_s\":");
  recording::append_shortest(out, static_cast<double>(kHistoryEveryRows) * kTickStep_s);
  out += ",\"columns\":[\"t\",\"axis1_x\",\"axis1_y\",\"axis1_z\",\"axis2_x\",\"axis2_y\",\"axis2_z\"],\"points\":[";
  std::lock_guard<std::mutex> lock(snapshot_mutex_);
  const Snapshot& s = *snapshot_;
  const std::size_t n = s.history.size();
  for (std::size_t i = 0; i < s.history_size; ++i) {
    const Snapshot::AxisPoint& p = s.history[(s.history_next + n - s.history_size + i) % n];
    if (i) out += ',';
    out += '[';
    recording::append_fixed(out, p.t_s, 2);
    for (const Vec3* v : {&p.axis1, &p.axis2}) {
      for (int k = 0; k < 3; ++k) {
        out += ',';
        if (!p.valid || !recording::append_fixed(out, (*v)[k], 4)) out += "null";
      }
    }
    out += ']';
  }
  out += "]}";
  return out;
}

std::string HttpServer::summary_line() const {
  char line[256];
  std::snprintf(line, sizeof line,
                "elbowd: http: clients served %llu, refused (limit %d) %llu, rows dropped for slow clients %llu, "
                "ring drops %llu, re-zeros requested %llu",
                static_cast<unsigned long long>(clients_served()), options_.max_clients,
                static_cast<unsigned long long>(clients_refused()),
                static_cast<unsigned long long>(client_dropped_total()),
                static_cast<unsigned long long>(ring_dropped()),
                static_cast<unsigned long long>(rezero_requests_.load()));
  return line;
}

// ------------------------------------------------------------------------------------------------
// libmicrohttpd callbacks

struct HttpCallbacks {
  static MHD_Result respond(MHD_Connection* connection, unsigned code, const std::string& body,
                            const char* content_type, const char* allow = nullptr) {
    MHD_Response* r = MHD_create_response_from_buffer(body.size(), const_cast<char*>(body.data()),
                                                      MHD_RESPMEM_MUST_COPY);
    if (r == nullptr) return MHD_NO;
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, content_type);
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    if (allow != nullptr) MHD_add_response_header(r, MHD_HTTP_HEADER_ALLOW, allow);
    const MHD_Result ret = MHD_queue_response(connection, code, r);
    MHD_destroy_response(r);
    return ret;
  }

  static MHD_Result error(MHD_Connection* connection, unsigned code, const std::string& message,
                          const char* allow = nullptr) {
    recording::JsonObject j;
    j.string("error", message);
    return respond(connection, code, j.done() + "\n", "application/json", allow);
  }

  static ssize_t reader(void* cls, uint64_t /*pos*/, char* buf, size_t max) {
    auto* st = static_cast<HttpServer::Stream*>(cls);
    HttpServer& server = *st->server;
    HttpServer::Slot& slot = *st->slot;
    for (;;) {
      if (st->offset < st->pending.size()) {
        const size_t n = std::min(max, st->pending.size() - st->offset);
        std::memcpy(buf, st->pending.data() + st->offset, n);
        st->offset += n;
        return static_cast<ssize_t>(n);
      }
      if (server.stopping_.load(std::memory_order_acquire)) return MHD_CONTENT_READER_END_OF_STREAM;
      st->pending.clear();
      st->offset = 0;
      // The client learns of its own drops as a separate event type, so the data events stay rows.
      const uint64_t dropped = slot.dropped.load(std::memory_order_relaxed);
      if (dropped != st->dropped_reported) {
        uint64_t base = 0;
        {
          std::lock_guard<std::mutex> lock(slot.meta_mutex);
          base = slot.dropped_base;
        }
        st->pending += "event: drops\ndata: {\"dropped_rows\":";
        st->pending += std::to_string(dropped - base);
        st->pending += "}\n\n";
        st->dropped_reported = dropped;
      }
      EventLine line;
      while (st->pending.size() < 16384 && slot.ring.pop(line)) {
        st->pending += "data: ";
        st->pending.append(line.text.data(), line.size);
        st->pending += "\n\n";
      }
      const int64_t now = monotonic_ns();
      if (!st->pending.empty()) {
        st->last_data_ns = now;
        continue;
      }
      if (now - st->last_data_ns > kKeepaliveNs) {
        st->pending = ": no rows\n\n";  // a comment: keeps proxies and the connection timeout happy
        st->last_data_ns = now;
        continue;
      }
      // Wait for a row, or for the client to go away: a closed view frees its place at once
      // instead of at the next failed send.
      pollfd pfds[2] = {{slot.wake_fd, POLLIN, 0}, {st->socket_fd, POLLRDHUP, 0}};
      if (::poll(pfds, st->socket_fd >= 0 ? 2 : 1, 250) > 0) {
        if (pfds[0].revents & POLLIN) drain_eventfd(slot.wake_fd);
        if (pfds[1].revents & (POLLRDHUP | POLLHUP | POLLERR)) return MHD_CONTENT_READER_END_WITH_ERROR;
      }
    }
  }

  static void free_stream(void* cls) {
    auto* st = static_cast<HttpServer::Stream*>(cls);
    st->slot->state.store(HttpServer::Slot::kClosing, std::memory_order_release);
    delete st;
  }

  static MHD_Result events(HttpServer& server, MHD_Connection* connection) {
    double rate_hz = 100.0;
    if (const char* rate = MHD_lookup_connection_value(connection, MHD_GET_ARGUMENT_KIND, "rate")) {
      char* end = nullptr;
      rate_hz = std::strtod(rate, &end);
      if (end == rate || *end != '\0' || !(rate_hz > 0.0) || rate_hz > 100.0)
        return error(connection, MHD_HTTP_BAD_REQUEST, "rate must be a number of rows per second in (0, 100]");
    }
    const uint32_t every = static_cast<uint32_t>(std::max(1L, std::lround(100.0 / rate_hz)));
    HttpServer::Slot* slot = nullptr;
    for (auto& s : server.slots_) {
      int expected = HttpServer::Slot::kFree;
      if (s->state.compare_exchange_strong(expected, HttpServer::Slot::kClaimed, std::memory_order_acq_rel)) {
        slot = s.get();
        break;
      }
    }
    if (slot == nullptr) {
      server.clients_refused_.fetch_add(1, std::memory_order_relaxed);
      std::string message("too many live-view clients (at most ");
      message += std::to_string(server.options_.max_clients);
      message += ", [output] http_max_clients): close another view and retry";
      MHD_Response* r = nullptr;
      recording::JsonObject j;
      j.string("error", message);
      const std::string body = j.done() + "\n";
      r = MHD_create_response_from_buffer(body.size(), const_cast<char*>(body.data()), MHD_RESPMEM_MUST_COPY);
      if (r == nullptr) return MHD_NO;
      MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, "application/json");
      MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "10");
      const MHD_Result ret = MHD_queue_response(connection, MHD_HTTP_SERVICE_UNAVAILABLE, r);
      MHD_destroy_response(r);
      return ret;
    }
    // Claimed: the distributor does not push to it, so this thread may empty the ring.
    EventLine stale;
    while (slot->ring.pop(stale)) {
    }
    drain_eventfd(slot->wake_fd);
    {
      std::lock_guard<std::mutex> lock(slot->meta_mutex);
      slot->peer = peer_of(connection);
      slot->sent_base = slot->sent.load(std::memory_order_relaxed);
      slot->dropped_base = slot->dropped.load(std::memory_order_relaxed);
      slot->rate_hz = 100.0 / every;
    }
    slot->decimation.store(every, std::memory_order_relaxed);
    auto* st = new HttpServer::Stream;
    st->server = &server;
    st->slot = slot;
    st->last_data_ns = monotonic_ns();
    st->dropped_reported = slot->dropped.load(std::memory_order_relaxed);
    st->pending = "retry: 2000\n\n";
    MHD_Response* r = MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 4096, &reader, st, &free_stream);
    if (r == nullptr) {
      delete st;
      slot->state.store(HttpServer::Slot::kFree, std::memory_order_release);
      return MHD_NO;
    }
    slot->state.store(HttpServer::Slot::kActive, std::memory_order_release);
    server.clients_served_.fetch_add(1, std::memory_order_relaxed);
    if (const MHD_ConnectionInfo* info = MHD_get_connection_info(connection, MHD_CONNECTION_INFO_CONNECTION_FD)) {
      st->socket_fd = info->connect_fd;
      ::setsockopt(info->connect_fd, SOL_SOCKET, SO_SNDBUF, &kStreamSendBufferBytes, sizeof kStreamSendBufferBytes);
    }
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, "text/event-stream");
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    const MHD_Result ret = MHD_queue_response(connection, MHD_HTTP_OK, r);
    MHD_destroy_response(r);  // freed (and free_stream called) when the connection ends
    return ret;
  }

  static MHD_Result rezero(HttpServer& server, MHD_Connection* connection) {
    if (server.options_.token.empty()) {
      server.rezero_refused_.fetch_add(1, std::memory_order_relaxed);
      return error(connection, MHD_HTTP_FORBIDDEN,
                   "re-zero over HTTP is disabled: no [output] http_token in elbowd's config");
    }
    std::string given;
    if (const char* auth = MHD_lookup_connection_value(connection, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION)) {
      if (std::strncmp(auth, "Bearer ", 7) == 0) given = auth + 7;
    }
    if (!constant_time_equal(given, server.options_.token)) {
      server.rezero_refused_.fetch_add(1, std::memory_order_relaxed);
      return error(connection, MHD_HTTP_FORBIDDEN,
                   given.empty() ? "re-zero needs the token: header 'Authorization: Bearer TOKEN'"
                                 : "wrong token");
    }
    server.status_.rezero_requested.store(true, std::memory_order_release);
    server.rezero_requests_.fetch_add(1, std::memory_order_relaxed);
    std::fprintf(stderr, "elbowd: http: re-zero requested by %s\n", peer_of(connection).c_str());
    return respond(connection, MHD_HTTP_ACCEPTED, "{\"rezero\":\"requested\"}\n", "application/json");
  }

  static MHD_Result access(void* cls, MHD_Connection* connection, const char* url, const char* method,
                           const char* /*version*/, const char* /*upload_data*/, size_t* upload_data_size,
                           void** con_cls) {
    auto& server = *static_cast<HttpServer*>(cls);
    static int first_call_marker;
    if (*con_cls == nullptr) {  // headers only so far; the body (if any) follows
      *con_cls = &first_call_marker;
      return MHD_YES;
    }
    if (*upload_data_size != 0) {  // no endpoint takes a body: read and ignore it
      *upload_data_size = 0;
      return MHD_YES;
    }
    const std::string path(url);
    const std::string m(method);
    const bool get = m == MHD_HTTP_METHOD_GET || m == MHD_HTTP_METHOD_HEAD;
    if (path == "/events") {
      if (m != MHD_HTTP_METHOD_GET) return error(connection, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET", "GET");
      return events(server, connection);
    }
    if (path == "/status") {
      if (!get) return error(connection, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET", "GET, HEAD");
      return respond(connection, MHD_HTTP_OK, server.status_json() + "\n", "application/json");
    }
    if (path == "/history") {
      if (!get) return error(connection, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET", "GET, HEAD");
      return respond(connection, MHD_HTTP_OK, server.history_json() + "\n", "application/json");
    }
    if (path == "/rezero") {
      if (m != MHD_HTTP_METHOD_POST) return error(connection, MHD_HTTP_METHOD_NOT_ALLOWED, "use POST", "POST");
      return rezero(server, connection);
    }
    const std::string file = path == "/" ? std::string("/index.html") : path;
    for (const auto& p : server.page_) {
      if (p.url != file) continue;
      if (!get) return error(connection, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET", "GET, HEAD");
      MHD_Response* r = MHD_create_response_from_buffer(p.body.size(), const_cast<char*>(p.body.data()),
                                                        MHD_RESPMEM_PERSISTENT);
      if (r == nullptr) return MHD_NO;
      MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, p.content_type.c_str());
      MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-cache");
      MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
      // Everything the page needs comes from elbowd itself.
      MHD_add_response_header(r, "Content-Security-Policy",
                              "default-src 'self'; connect-src 'self'; img-src 'self' data:; frame-ancestors 'none'");
      const MHD_Result ret = MHD_queue_response(connection, MHD_HTTP_OK, r);
      MHD_destroy_response(r);
      return ret;
    }
    std::string message("no such page: ");
    message += path.size() > 200 ? path.substr(0, 200) : path;
    message += " (try /, /events, /status, /history or POST /rezero)";
    return error(connection, MHD_HTTP_NOT_FOUND, message);
  }
};

namespace {

MHD_Result http_access(void* cls, MHD_Connection* connection, const char* url, const char* method,
                       const char* version, const char* upload_data, size_t* upload_data_size, void** con_cls) {
  return HttpCallbacks::access(cls, connection, url, method, version, upload_data, upload_data_size, con_cls);
}

}  // namespace

}  // namespace elbowcal::firmware
