// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The host board's operating side: its clock, the pseudo-terminal, the control lines, the
// reset, and main(), which runs the sketch's setup() and then loop() for ever (the Arduino
// functions and Arduino-FOC's hardware hooks on top of it: host_arduino.cpp).
//
//   nt_event_control_board_host --link PATH [--log FILE] [--R OHM] [--L H] [--psi WB]
//       [--J KGM2] [--B NMS] [--pole-pairs N] [--bus-v V] [--load T:NM,...]
//       [--current-noise-a A] [--seed N] [--initial-speed-rad-s W] [--reset-on-open 0|1]
//       [--rx-buffer-bytes N]
//
// It publishes the pty's slave at --link and prints "plugged <slave>" on stdout; its stdin
// takes the control lines of the simulated board's process form: summary (one JSON line),
// reset (the MCU resets with the port open: the process executes itself again, so every
// object of the firmware starts from its power-up state; the motor keeps turning), fault
// (the driver's own protection shuts the outputs, latched), disable (the sketch calls
// motor.disable()), unplug, plug, quit (or EOF), answered "ok <word>" / "plugged <slave>" /
// "unplugged"; the JSON summary is the last line on quit, SIGTERM or SIGINT.  --log appends
// every line the firmware read (and plug events) as JSON lines, as the simulated board does.
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <deque>
#include <string>
#include <vector>

#include "host.h"
#include "host_params.h"

// ---- state -----------------------------------------------------------------------------------
namespace {

HostParams params;
char** g_argv;

int64_t origin_ns = 0;  // CLOCK_MONOTONIC at power-up (moved on by skipped backlogs)
int64_t vt_ns = 0;      // the board's time
int time_calls = 0;     // micros()/millis() calls since another hardware access
int64_t skipped_ns = 0;
bool in_delay = false;

int master_fd = -1, slave_fd = -1, watch_fd = -1;
std::string slave_path;
int session = 0, opens = 0, resets = 0;
long rx_bytes = 0, tx_bytes = 0, rx_overflow_bytes = 0, tx_dropped_bytes = 0;
long lines_received = 0, loop_calls = 0;
std::string rx_ring, tx_buf, rx_line, control_line;
FILE* wire_log = nullptr;
bool disable_requested = false;
bool booting = true;  // setup() has not returned
// the watchdog's trips (its flag rising after a loop() call, as the sketch prints WD:expired):
// how many since power-up, and the last one's instant on the board's clock (its time placed on
// CLOCK_MONOTONIC: origin + board time) and on CLOCK_MONOTONIC when the loop ran it
int wd_trips = 0;
bool wd_was_tripped = false;
int64_t wd_trip_board_ns = -1, wd_trip_mono_ns = -1;
HostSketchState bound;  // pins of the sketch's objects, read once at start

int64_t mono_ns() {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

double wall_s() { return mono_ns() * 1e-9; }

void say(const std::string& text) {  // a control answer on stdout
  std::string line = text + "\n";
  ssize_t r = write(1, line.data(), line.size());
  (void)r;
}

std::string json_escape(const std::string& s) {
  std::string out;
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += (char)c;
    } else if (c < 0x20 || c >= 0x7f) {
      char buf[8];
      snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += (char)c;
    }
  }
  return out;
}

void log_json(const std::string& body) {
  if (!wire_log) return;
  fprintf(wire_log, "{\"t\": %.6f, \"session\": %d, %s}\n", wall_s(), session, body.c_str());
  fflush(wire_log);
}

void flush_tx() {
  if (tx_buf.empty()) return;
  if (master_fd < 0) {
    tx_dropped_bytes += tx_buf.size();
    tx_buf.clear();
    return;
  }
  ssize_t n = write(master_fd, tx_buf.data(), tx_buf.size());
  if (n < 0) n = 0;
  tx_bytes += n;
  tx_dropped_bytes += tx_buf.size() - n;  // the pty's buffer is full: nobody reads
  tx_buf.clear();
}

// ---- the serial port ---------------------------------------------------------------------------
void unplug() {
  if (master_fd < 0) return;
  flush_tx();
  unlink(params.link.c_str());
  close(master_fd);
  close(slave_fd);
  if (watch_fd >= 0) close(watch_fd);
  master_fd = slave_fd = watch_fd = -1;
  log_json("\"event\": \"unplugged\"");
}

void watch_opens() {
  watch_fd = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
  if (watch_fd >= 0 && inotify_add_watch(watch_fd, slave_path.c_str(), IN_OPEN) < 0) {
    close(watch_fd);
    watch_fd = -1;
  }
}

void plug() {
  if (master_fd >= 0) return;
  master_fd = posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (master_fd < 0 || grantpt(master_fd) || unlockpt(master_fd)) {
    perror("pty");
    exit(2);
  }
  slave_path = ptsname(master_fd);
  slave_fd = open(slave_path.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
  struct termios tio;
  tcgetattr(slave_fd, &tio);
  cfmakeraw(&tio);
  tcsetattr(slave_fd, TCSANOW, &tio);
  fcntl(master_fd, F_SETFL, fcntl(master_fd, F_GETFL) | O_NONBLOCK);
  session++;
  std::string tmp = params.link + "." + std::to_string(getpid()) + "." + std::to_string(session) + ".tmp";
  unlink(tmp.c_str());
  if (symlink(slave_path.c_str(), tmp.c_str()) || rename(tmp.c_str(), params.link.c_str())) {
    perror("link");
    exit(2);
  }
  watch_opens();
  log_json("\"event\": \"plugged\", \"slave\": \"" + json_escape(slave_path) + "\"");
}

int count_opens() {
  int n = 0;
  char buf[4096];
  while (watch_fd >= 0) {
    ssize_t r = read(watch_fd, buf, sizeof buf);
    if (r <= 0) break;
    for (ssize_t i = 0; i + (ssize_t)sizeof(struct inotify_event) <= r;) {
      struct inotify_event* ev = (struct inotify_event*)(buf + i);
      n += (ev->mask & IN_OPEN) != 0;
      i += sizeof(struct inotify_event) + ev->len;
    }
  }
  opens += n;
  return n;
}

// Bytes read from the pty wait, stamped with their arrival on the board's clock, until the
// board's time has reached it: a board catching up on a backlog sees them when it would have.
std::deque<std::pair<int64_t, std::string>> rx_pending;
size_t rx_pending_bytes = 0;
const size_t RX_PENDING_MAX = 65536;  // beyond it, the bytes wait in the pty

void release_rx() {
  while (!rx_pending.empty() && rx_pending.front().first <= vt_ns) {
    std::string& chunk = rx_pending.front().second;
    size_t room = params.rx_buffer_bytes ? params.rx_buffer_bytes - rx_ring.size() : chunk.size();
    if (room == 0 && !in_delay) return;  // what does not fit waits, as on a wire
    size_t n = room < chunk.size() ? room : chunk.size();
    rx_ring.append(chunk, 0, n);
    if (room == 0) {
      // while the firmware is held in delay() the bytes on the wire find the ring full and are
      // lost (as the UART's)
      n = chunk.size();
      rx_overflow_bytes += n;
    }
    rx_pending_bytes -= n;
    if (n == chunk.size()) {
      rx_pending.pop_front();
    } else {
      chunk.erase(0, n);
    }
  }
}

void read_serial() {
  if (master_fd < 0) return;
  char buf[4096];
  int64_t arrived = mono_ns() - origin_ns;
  while (rx_pending_bytes < RX_PENDING_MAX) {
    ssize_t n = read(master_fd, buf, sizeof buf);
    if (n <= 0) break;
    rx_bytes += n;
    rx_pending.emplace_back(arrived, std::string(buf, n));
    rx_pending_bytes += n;
  }
  release_rx();
}

// ---- reset, summary, control -------------------------------------------------------------------
std::string seconds_or_null(int64_t ns) {
  if (ns < 0) return "null";
  char buf[32];
  snprintf(buf, sizeof buf, "%.6f", ns * 1e-9);
  return buf;
}

std::string summary() {
  HostSketchState s;
  host_sketch_state(&s);
  double theta, w, i_q, i_d, u_q;
  motor_model_state(&theta, &w, &i_q, &i_d, &u_q);
  const char* drive = params.driver_fault ? "coasting"
                      : !motor_model_driven() ? "coasting"
                      : s.enabled ? "on"
                      : "shorted";
  char buf[2048];
  snprintf(buf, sizeof buf,
           "{\"board\": \"real\", \"session\": %d, \"plugged\": %s, \"link\": \"%s\", "
           "\"slave\": \"%s\", \"steps\": %ld, \"board_time_s\": %.6f, \"skipped_s\": %.6f, "
           "\"lines_received\": %ld, \"rx_bytes\": %ld, \"tx_bytes\": %ld, "
           "\"rx_overflow_bytes\": %ld, \"tx_dropped_bytes\": %ld, \"verbose\": %d, "
           "\"enabled\": %d, \"target\": %.9g, \"voltage_q_v\": %.9g, "
           "\"voltage_limit_v\": %.9g, \"modulation\": %d, \"monitor_downsample\": %d, "
           "\"velocity_lpf_tf_s\": %.9g, \"current_lpf_tf_s\": %.9g, "
           "\"watchdog_tripped\": %d, \"speed_rad_s\": %.9g, \"i_q_a\": %.9g, "
           "\"i_d_a\": %.9g, \"angle_rad\": %.9g, \"applied_voltage_v\": %.9g, "
           "\"drive\": \"%s\", \"driver_fault\": %s, \"tripped\": false, \"resets\": %d, "
           "\"opens\": %d, \"booting\": %s, \"watchdog_timeout_ms\": %d, "
           "\"watchdog_trips\": %d, \"watchdog_trip_clock\": %s, "
           "\"watchdog_trip_monotonic\": %s}",
           session, master_fd >= 0 ? "true" : "false", json_escape(params.link).c_str(),
           json_escape(slave_path).c_str(), loop_calls, vt_ns * 1e-9, skipped_ns * 1e-9,
           lines_received, rx_bytes, tx_bytes, rx_overflow_bytes, tx_dropped_bytes, s.verbose,
           s.enabled, s.target, s.voltage_q, s.voltage_limit, s.modulation,
           s.monitor_downsample, s.velocity_lpf_tf, s.current_lpf_tf, s.watchdog_tripped, w, i_q,
           i_d, theta, u_q, drive, params.driver_fault ? "true" : "false", resets, opens,
           booting ? "true" : "false", host_watchdog_timeout_ms(), wd_trips,
           seconds_or_null(wd_trip_board_ns).c_str(), seconds_or_null(wd_trip_mono_ns).c_str());
  return buf;
}

[[noreturn]] void quit() {
  flush_tx();
  say(summary());
  unplug();
  if (wire_log) fclose(wire_log);
  _exit(0);
}

void on_signal(int) {
  flush_tx();
  say(summary());
  _exit(0);
}

[[noreturn]] void reset() {
  // the MCU resets, the port stays open: the process runs itself again with the pty, the
  // counters and the motor's state handed over (nothing of the firmware's state survives)
  flush_tx();
  log_json("\"event\": \"reset\"");
  double theta, w, i_q, i_d, u_q;
  motor_model_state(&theta, &w, &i_q, &i_d, &u_q);
  char state[1024];
  int64_t load_age = params.load_started ? vt_ns - params.load_start_ns : -1;
  snprintf(state, sizeof state, "%d %d %s %d %d %d %ld %ld %ld %ld %.17g %.17g %lld %d", master_fd,
           slave_fd, slave_path.c_str(), session, opens, resets + 1, rx_bytes, tx_bytes,
           rx_overflow_bytes, lines_received, theta, w, (long long)load_age,
           params.driver_fault ? 1 : 0);
  setenv("NTEC_HOST_RESET_STATE", state, 1);
  if (master_fd >= 0) {
    fcntl(master_fd, F_SETFD, 0);
    fcntl(slave_fd, F_SETFD, 0);
  }
  if (wire_log) fclose(wire_log);
  execv("/proc/self/exe", g_argv);
  perror("reset");
  _exit(3);
}

void control(const std::string& word) {
  if (word == "summary") {
    say(summary());
  } else if (word == "reset") {
    say("ok reset");
    reset();
  } else if (word == "fault") {
    params.driver_fault = true;
    log_json("\"event\": \"fault\"");
    say("ok fault");
  } else if (word == "disable") {
    disable_requested = true;  // run by main() between two loop() calls
    say("ok disable");
  } else if (word == "unplug") {
    unplug();
    say("unplugged");
  } else if (word == "plug") {
    plug();
    say("plugged " + slave_path);
  } else if (word == "quit") {
    quit();
  } else if (!word.empty()) {
    fprintf(stderr, "unknown control line '%s'\n", word.c_str());
  }
}

void read_control() {
  struct pollfd pfd = {0, POLLIN, 0};
  while (poll(&pfd, 1, 0) > 0) {
    if (pfd.revents & POLLNVAL) return;
    char buf[256];
    ssize_t n = read(0, buf, sizeof buf);
    if (n <= 0) quit();  // EOF: the test's end of the pipe closed
    for (ssize_t i = 0; i < n; i++) {
      if (buf[i] == '\n') {
        std::string word = control_line;
        control_line.clear();
        while (!word.empty() && (word.back() == '\r' || word.back() == ' ')) word.pop_back();
        control(word);
      } else {
        control_line += buf[i];
      }
    }
  }
}

// ---- the clock -----------------------------------------------------------------------------------
void clock_sync() {
  if (origin_ns == 0) origin_ns = mono_ns();  // power-up: the first clock use (static objects)
  int64_t wall = mono_ns() - origin_ns;
  if (vt_ns > wall + HOST_BATCH_NS) {
    flush_tx();
    host_poll_io();
    wall = mono_ns() - origin_ns;
    while (vt_ns > wall) {  // asleep until the wall clock is there, or input arrives
      int64_t ms = (vt_ns - wall) / 1000000 + 1;
      struct pollfd pfd[2] = {{0, POLLIN, 0}, {master_fd, POLLIN, 0}};
      int ready = poll(pfd, master_fd >= 0 ? 2 : 1, (int)ms);
      if (ready > 0) host_poll_io();
      wall = mono_ns() - origin_ns;
      if (!in_delay) break;  // at a loop's pace, input is run at once
    }
  } else if (vt_ns + HOST_BACKLOG_NS < wall) {  // starved for longer than it can replay
    skipped_ns += wall - vt_ns;
    origin_ns += wall - vt_ns;
  }  // behind by less: the loop runs without sleeping until it has caught up
}

}  // namespace

HostParams& host_params() { return params; }

int64_t host_now_ns() { return vt_ns; }

void host_advance_ns(int64_t ns) {
  vt_ns += ns;
  clock_sync();
}

void host_poll_io() {
  // one poll() for the three inputs, then only the reads that have something
  struct pollfd pfd[3] = {{watch_fd, POLLIN, 0}, {master_fd, POLLIN, 0}, {0, POLLIN, 0}};
  if (poll(pfd, 3, 0) <= 0) return;
  if ((pfd[0].revents & POLLIN) && count_opens() > 0 && params.reset_on_open) reset();
  if (pfd[1].revents & POLLIN) read_serial();
  if (pfd[2].revents & (POLLIN | POLLHUP)) read_control();
}

// ---- what the Arduino side (host_arduino.cpp) reaches ---------------------------------------------
void host_hardware_access() { time_calls = 0; }

int host_time_call() { return ++time_calls; }

void host_set_pin(int pin, bool high) {
  if (pin == bound.enable_pin) motor_model_set_enable(high);
}

int host_cs_phase(int pin) { return pin == bound.cs_pin_a ? 0 : pin == bound.cs_pin_b ? 1 : 2; }

int host_delay_ns(int64_t ns) {
  bool was = in_delay;
  in_delay = true;
  host_advance_ns(ns);
  in_delay = was;
  return 0;
}

int host_rx_available() {
  static int64_t polled_ns = -1;
  if (rx_ring.empty()) release_rx();
  if (rx_ring.empty() && vt_ns - polled_ns >= 20000) {  // the UART's ring, seen every 20 us
    polled_ns = vt_ns;
    host_poll_io();
  }
  return (int)rx_ring.size();
}

int host_rx_peek() { return rx_ring.empty() ? -1 : (unsigned char)rx_ring[0]; }

int host_rx_read() {
  if (rx_ring.empty()) return -1;
  unsigned char c = rx_ring[0];
  rx_ring.erase(0, 1);
  if (c == '\n') {
    lines_received++;
    if (!params.load_started && rx_line.size() > 2 && rx_line[1] == 'E' &&
        atof(rx_line.c_str() + 2) != 0.0) {
      params.load_started = true;  // the load schedule runs from the first enable
      params.load_start_ns = vt_ns;
    }
    log_json("\"rx\": \"" + json_escape(rx_line) + "\", \"step\": " + std::to_string(loop_calls));
    rx_line.clear();
  } else if (rx_line.size() < 256) {
    rx_line += (char)c;
  }
  return c;
}

void host_tx(const uint8_t* data, size_t size) {
  tx_buf.append((const char*)data, size);
  if (tx_buf.size() >= 512) flush_tx();
}

// ---- main --------------------------------------------------------------------------------------
namespace {

std::vector<double> split_load(const std::string& text, bool torque) {
  std::vector<double> out;
  size_t i = 0;
  while (i < text.size()) {
    size_t comma = text.find(',', i);
    std::string item = text.substr(i, comma == std::string::npos ? std::string::npos : comma - i);
    size_t colon = item.find(':');
    if (colon == std::string::npos) {
      fprintf(stderr, "error: --load must be T:NM,... (s:N m), got '%s'\n", text.c_str());
      exit(2);
    }
    out.push_back(atof(torque ? item.c_str() + colon + 1 : item.substr(0, colon).c_str()));
    if (comma == std::string::npos) break;
    i = comma + 1;
  }
  return out;
}

double number(const char* name, const char* text) {
  char* end;
  double v = strtod(text, &end);
  if (*text == '\0' || *end != '\0') {
    fprintf(stderr, "error: %s must be a number, got '%s'\n", name, text);
    exit(2);
  }
  return v;
}

void parse(int argc, char** argv, double* initial_w) {
  for (int i = 1; i < argc; i++) {
    std::string a = argv[i];
    if (i + 1 >= argc) {
      fprintf(stderr, "error: %s needs a value\n", a.c_str());
      exit(2);
    }
    const char* v = argv[++i];
    if (a == "--link") params.link = v;
    else if (a == "--log") params.log_path = v;
    else if (a == "--R") params.R = number("--R", v);
    else if (a == "--L") params.L = number("--L", v);
    else if (a == "--psi") params.psi = number("--psi", v);
    else if (a == "--J") params.J = number("--J", v);
    else if (a == "--B") params.B = number("--B", v);
    else if (a == "--pole-pairs") params.pole_pairs = (int)number("--pole-pairs", v);
    else if (a == "--bus-v") params.bus_v = number("--bus-v", v);
    else if (a == "--current-noise-a") params.current_noise_a = number("--current-noise-a", v);
    else if (a == "--seed") params.seed = (unsigned)number("--seed", v);
    else if (a == "--initial-speed-rad-s") *initial_w = number("--initial-speed-rad-s", v);
    else if (a == "--reset-on-open") params.reset_on_open = number("--reset-on-open", v) != 0;
    else if (a == "--rx-buffer-bytes") params.rx_buffer_bytes = (int)number("--rx-buffer-bytes", v);
    else if (a == "--load") {
      params.load_times_s = split_load(v, false);
      params.load_torque_nm = split_load(v, true);
    } else {
      fprintf(stderr, "error: unknown option %s\n", a.c_str());
      exit(2);
    }
  }
  if (params.link.empty()) {
    fprintf(stderr, "error: --link is required\n");
    exit(2);
  }
  if (!(params.R > 0 && params.L > 0 && params.psi > 0 && params.J > 0 && params.B >= 0 &&
        params.pole_pairs > 0 && params.bus_v > 0 && params.current_noise_a >= 0 &&
        params.rx_buffer_bytes >= 0)) {
    fprintf(stderr, "error: R, L, psi, J, pole-pairs, bus-v must be > 0; B, "
                    "current-noise-a, rx-buffer-bytes >= 0\n");
    exit(2);
  }
}

}  // namespace

extern "C" void setup(void);  // as api/Common.h declares them
extern "C" void loop(void);

int main(int argc, char** argv) {
  g_argv = argv;
  double theta = 0.0, w = 0.0;
  parse(argc, argv, &w);
  if (!params.log_path.empty()) wire_log = fopen(params.log_path.c_str(), "a");
  const char* handed = getenv("NTEC_HOST_RESET_STATE");
  if (handed) {
    char path[512];
    long long load_age;
    int fault;
    sscanf(handed, "%d %d %511s %d %d %d %ld %ld %ld %ld %lf %lf %lld %d", &master_fd,
           &slave_fd, path, &session, &opens, &resets, &rx_bytes, &tx_bytes,
           &rx_overflow_bytes, &lines_received, &theta, &w, &load_age, &fault);
    unsetenv("NTEC_HOST_RESET_STATE");
    slave_path = path;
    fcntl(master_fd, F_SETFD, FD_CLOEXEC);
    fcntl(slave_fd, F_SETFD, FD_CLOEXEC);
    fcntl(master_fd, F_SETFL, fcntl(master_fd, F_GETFL) | O_NONBLOCK);
    watch_opens();
    params.driver_fault = fault != 0;
    if (load_age >= 0) {
      params.load_started = true;
      params.load_start_ns = -load_age;
    }
  } else {
    plug();
    say("plugged " + slave_path);
  }
  motor_model_init(theta, w);
  host_sketch_state(&bound);
  signal(SIGTERM, on_signal);
  signal(SIGINT, on_signal);
  signal(SIGPIPE, SIG_IGN);
  setup();
  booting = false;
  for (;;) {
    loop();
    loop_calls++;
    bool tripped = host_watchdog_tripped() != 0;
    if (tripped && !wd_was_tripped) {
      wd_trips++;
      wd_trip_board_ns = origin_ns + vt_ns;
      wd_trip_mono_ns = mono_ns();
    }
    wd_was_tripped = tripped;
    if (disable_requested) {
      disable_requested = false;
      host_sketch_disable();
      log_json("\"event\": \"disable\"");
    }
    if ((loop_calls & 63) == 0) host_poll_io();
  }
}
