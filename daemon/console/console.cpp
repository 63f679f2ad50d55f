// SPDX-License-Identifier: BSD-3-Clause
//
// `lodestone console`: libmosquitto's network thread hands every message to a bounded queue
// and wakes the one poll loop here, which applies it to the Model and tells the page's event
// streams. HTTP is served by the same loop: non-blocking sockets, a bounded request head, a
// bounded output per client (a stream that does not read is closed, not waited for). With
// --gateway, an Editor thread holds a connection to lodestoned under a console token and makes
// the content edits that POST /api/content asks for, one at a time; its answers wake the loop.
#include <algorithm>
#include <arpa/inet.h>
#include <cmath>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fcntl.h>
#include <functional>
#include <memory>
#include <mutex>
#include <netdb.h>
#include <netinet/in.h>
#include <optional>
#include <poll.h>
#include <random>
#include <stdexcept>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <thread>
#include <unistd.h>

#include "lodestone.pb.h"
#include "lodestone_client.h"

#include "console/console.hpp"
#include "core/config_keys.hpp"
#include "service/body_json.hpp"
#include "service/host_port.hpp"
#include "service/log.hpp"
#include "service/mqtt.hpp"

namespace lodestone::console
{

namespace
{

constexpr std::size_t kMaxHead = 8192;    // request line and headers
constexpr std::size_t kMaxBody = 4096;    // a POST's form
constexpr std::size_t kMaxOut = 8u << 20; // queued for one client
constexpr std::size_t kMaxClients = 64;
constexpr std::size_t kMaxQueue = 20000; // messages waiting for the loop
constexpr double kHeadTimeout_s = 10;    // to send a whole request head
constexpr double kAnswerTimeout_s = 30;  // for the peer to read an answer
constexpr double kLinger_s = 2;          // after the answer, for the peer to close
constexpr double kEditWait_s = 60;       // for the gateway's verdict on an edit
constexpr double kMapEvery_s = 1, kConsoleEvery_s = 2, kKeepalive_s = 15;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int)
{
	g_stop = 1;
}

double mono_s()
{
	return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
		.count();
}

// One content edit, as POST /api/content asked for it, and its answer.
struct EditJob {
	std::uint64_t request = 0; // the HTTP request waiting for it
	lsc_anchor anchor{};
};
struct EditAnswer {
	std::uint64_t request = 0;
	int code = 200;
	const char *reason = "OK";
	std::string body; // JSON
};

// An anchor as the gateway publishes it on PREFIX/content/ID (proto3 JSON: payload base64,
// defaults left out), so that the page reads an answer as it reads the broker.
std::string anchor_json(const lsc_anchor &a)
{
	static thread_local ls_envelope e;
	e = ls_envelope{};
	e.which_body = lodestone_v1_Envelope_content_tag;
	lodestone_v1_ContentAnchor &m = e.body.content;
	std::memcpy(m.id, a.id, sizeof(m.id));
	m.has_pose = m.pose.has_position = m.pose.has_orientation = true;
	m.pose.position = {a.position[0], a.position[1], a.position[2]};
	m.pose.orientation.w = a.orientation[0];
	m.pose.orientation.x = a.orientation[1];
	m.pose.orientation.y = a.orientation[2];
	m.pose.orientation.z = a.orientation[3];
	m.payload.size = static_cast<pb_size_t>(std::min(a.payload_len, sizeof(m.payload.bytes)));
	std::memcpy(m.payload.bytes, a.payload, m.payload.size);
	std::memcpy(m.owner, a.owner, sizeof(m.owner));
	m.version = a.version;
	m.deleted = a.deleted != 0;
	m.updated_us = a.updated_us;
	return service::body_json(e);
}

// The connection to lodestoned that edits go through: its own thread, so that connecting or
// waiting for the gateway's answer never holds up the page's streams. It connects when the
// first edit comes (and again after the gateway went away), reads and drops the content
// changes the gateway sends between edits, and answers each edit with the gateway's verdict.
class Editor
{
      public:
	static constexpr std::size_t kMaxJobs = 16;
	static constexpr int kAnswerMs = 5000;

	Editor(const ConsoleOptions &o, std::function<void()> wake)
	    : o_(o), wake_(std::move(wake)), thread_([this] { run(); })
	{
	}
	~Editor()
	{
		{
			std::lock_guard<std::mutex> l(mu_);
			stop_ = true;
		}
		cv_.notify_one();
		thread_.join();
		lsc_close(c_);
	}
	bool submit(const EditJob &j)
	{
		{
			std::lock_guard<std::mutex> l(mu_);
			if (jobs_.size() >= kMaxJobs) {
				return false;
			}
			jobs_.push_back(j);
		}
		cv_.notify_one();
		return true;
	}
	std::deque<EditAnswer> answers()
	{
		std::lock_guard<std::mutex> l(mu_);
		std::deque<EditAnswer> a;
		a.swap(answers_);
		return a;
	}
	bool connected() const noexcept
	{
		return connected_.load();
	}
	std::uint64_t accepted() const noexcept
	{
		return accepted_.load();
	}
	std::uint64_t refused() const noexcept
	{
		return refused_.load();
	}

      private:
	void run()
	{
		for (;;) {
			EditJob j;
			{
				std::unique_lock<std::mutex> l(mu_);
				cv_.wait_for(l, std::chrono::milliseconds(200),
					     [this] { return stop_ || !jobs_.empty(); });
				if (stop_) {
					return;
				}
				if (jobs_.empty()) {
					l.unlock();
					idle();
					continue;
				}
				j = jobs_.front();
				jobs_.pop_front();
			}
			EditAnswer a = edit(j);
			a.request = j.request;
			(a.code == 200 ? accepted_ : refused_)++;
			{
				std::lock_guard<std::mutex> l(mu_);
				answers_.push_back(std::move(a));
			}
			wake_();
		}
	}

	void disconnect()
	{
		lsc_close(c_);
		c_ = nullptr;
		connected_ = false;
	}

	// between edits: take what the gateway sends, so that its buffer for us never fills
	void idle()
	{
		if (c_ == nullptr) {
			return;
		}
		if (lsc_read(c_) < 0) {
			service::log(service::Level::error, "gateway %s: the connection closed",
				     o_.gateway.c_str());
			disconnect();
			return;
		}
		lsc_event e;
		while (lsc_next_event(c_, &e) == 1) {
		}
	}

	static EditAnswer answer(int code, const char *reason, const std::string &what,
				 const std::string &text)
	{
		return {0, code, reason,
			"{\"ok\":false,\"error\":" + json_string(what) +
				",\"text\":" + json_string(text) + "}"};
	}

	// Connect to the gateway: "" on success, else why (and *token: it refused the token).
	std::string connect(bool *token)
	{
		std::string host, port;
		service::split_host_port(o_.gateway, host, port);
		lsc_options lo{};
		lo.host = host.c_str();
		lo.port = port.c_str();
		lo.token = o_.token.c_str();
		lo.capabilities = LSC_CAP_CONTENT;
		lo.software = "lodestone-console";
		lo.tls = !o_.gateway_ca.empty();
		lo.tls_ca_file = lo.tls ? o_.gateway_ca.c_str() : nullptr;
		lo.timeout_ms = 3000;
		char err[256] = "";
		const int r = lsc_connect(&lo, &c_, err, sizeof(err));
		if (r != 0) {
			c_ = nullptr;
			*token = r == -EACCES;
			service::log(service::Level::error, "gateway %s: %s", o_.gateway.c_str(),
				     err);
			return err[0] != '\0' ? err : "cannot connect";
		}
		connected_ = true;
		service::log(service::Level::info, "gateway %s: connected for edits",
			     o_.gateway.c_str());
		return "";
	}

	EditAnswer edit(const EditJob &j)
	{
		// A connection found closed before anything is sent (a gateway restarted since the
		// last edit) is made again at once: nothing of this edit can have reached it.
		for (int attempt = 0; attempt < 2 && (c_ == nullptr || attempt == 0); attempt++) {
			if (c_ == nullptr) {
				bool token = false;
				const std::string why = connect(&token);
				if (!why.empty()) {
					return token ? answer(502, "Bad Gateway", "token",
							      "the gateway refused the console's "
							      "token: " +
								      why)
						     : answer(502, "Bad Gateway", "gateway",
							      "cannot reach the gateway " +
								      o_.gateway + ": " + why);
				}
			}
			idle();
		}
		if (c_ == nullptr) {
			return answer(502, "Bad Gateway", "gateway",
				      "the gateway closed the connection");
		}
		std::uint32_t seq = 0;
		if (lsc_send_anchor(c_, &j.anchor, &seq) != 0 || lsc_flush(c_) < 0) {
			disconnect();
			return answer(502, "Bad Gateway", "gateway", "cannot send to the gateway");
		}
		const auto end =
			std::chrono::steady_clock::now() + std::chrono::milliseconds(kAnswerMs);
		for (;;) {
			const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
						  end - std::chrono::steady_clock::now())
						  .count();
			if (left <= 0) {
				return answer(504, "Gateway Timeout", "timeout",
					      "no answer from the gateway within 5 s");
			}
			if (lsc_wait(c_, static_cast<int>(left)) < 0) {
				disconnect();
				return answer(502, "Bad Gateway", "gateway",
					      "the gateway closed the connection");
			}
			lsc_event e;
			while (lsc_next_event(c_, &e) == 1) {
				if (e.type == LSC_EVENT_ERROR && e.u.error.ref_seq == seq) {
					return refusal(e.u.error.code, e.u.error.text);
				}
				// the gateway names the new state with the id this edit gave
				if (e.type == LSC_EVENT_CONTENT &&
				    std::strcmp(e.u.anchor.id, j.anchor.id) == 0 &&
				    e.u.anchor.version == j.anchor.version + 1) {
					return {0, 200, "OK",
						"{\"ok\":true,\"anchor\":" +
							anchor_json(e.u.anchor) + "}"};
				}
			}
		}
	}

	static EditAnswer refusal(int code, const char *text)
	{
		switch (code) {
		case lodestone_v1_ErrorCode_ERROR_CONFLICT:
			return answer(409, "Conflict", "conflict", text);
		case lodestone_v1_ErrorCode_ERROR_PERMISSION:
			return answer(403, "Forbidden", "permission", text);
		case lodestone_v1_ErrorCode_ERROR_NOT_FOUND:
			return answer(404, "Not Found", "not_found", text);
		case lodestone_v1_ErrorCode_ERROR_MALFORMED:
			return answer(400, "Bad Request", "invalid", text);
		default:
			return answer(502, "Bad Gateway", "gateway", text);
		}
	}

	const ConsoleOptions &o_;
	std::function<void()> wake_;
	lsc_client *c_ = nullptr; // the thread's only
	std::mutex mu_;
	std::condition_variable cv_;
	std::deque<EditJob> jobs_;
	std::deque<EditAnswer> answers_;
	bool stop_ = false;
	std::atomic<bool> connected_{false};
	std::atomic<std::uint64_t> accepted_{0}, refused_{0};
	std::thread thread_; // last: it starts once the rest is built
};

// application/x-www-form-urlencoded: name=value&... (+ for space, %XX); false if malformed
bool parse_form(const std::string &body, std::map<std::string, std::string> &out)
{
	auto hex = [](char h) -> int {
		return h >= '0' && h <= '9'   ? h - '0'
		       : h >= 'a' && h <= 'f' ? h - 'a' + 10
		       : h >= 'A' && h <= 'F' ? h - 'A' + 10
					      : -1;
	};
	auto decode = [&](std::string_view s, std::string &d) {
		d.clear();
		for (std::size_t i = 0; i < s.size(); i++) {
			if (s[i] == '+') {
				d += ' ';
			} else if (s[i] == '%') {
				if (i + 2 >= s.size()) {
					return false;
				}
				const int a = hex(s[i + 1]), b = hex(s[i + 2]);
				if (a < 0 || b < 0) {
					return false;
				}
				d += static_cast<char>(a * 16 + b);
				i += 2;
			} else {
				d += s[i];
			}
		}
		return true;
	};
	std::size_t at = 0;
	while (at <= body.size() && !body.empty()) {
		const std::size_t amp = std::min(body.find('&', at), body.size());
		const std::string_view kv(body.data() + at, amp - at);
		if (!kv.empty()) {
			const std::size_t eq = kv.find('=');
			std::string k, v;
			if (!decode(kv.substr(0, eq), k) ||
			    (eq != std::string_view::npos && !decode(kv.substr(eq + 1), v)) ||
			    out.count(k) != 0) {
				return false;
			}
			out[k] = v;
		}
		at = amp + 1;
	}
	return true;
}

struct Client {
	int fd = -1;
	std::string in;
	std::string out;
	std::size_t out_off = 0;
	double since = 0;       // accepted
	bool stream = false;    // /api/events
	bool closing = false;   // close once out is written
	bool lingering = false; // answered and half-closed: reading until the peer closes
	double last_sent = 0;
	std::uint64_t edit = 0; // waiting for the Editor's answer to this request
};

// The wall clock [µs since the epoch], which the gateways' segment revisions are on.
std::uint64_t wall_us()
{
	return static_cast<std::uint64_t>(
		std::chrono::duration_cast<std::chrono::microseconds>(
			std::chrono::system_clock::now().time_since_epoch())
			.count());
}

class Console
{
      public:
	explicit Console(const ConsoleOptions &o) : o_(o), model_(o.prefix, o.cell_m)
	{
		model_.set_half_life_days(o.map_half_life_days, o.map_half_life_given);
		std::string host, port;
		service::split_host_port(o.listen, host, port);
		addrinfo hints{}, *res = nullptr;
		hints.ai_family = AF_UNSPEC;
		hints.ai_socktype = SOCK_STREAM;
		hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
		const int g = getaddrinfo(host.empty() ? nullptr : host.c_str(), port.c_str(),
					  &hints, &res);
		if (g != 0) {
			throw std::runtime_error("--listen " + o.listen + ": " + gai_strerror(g));
		}
		std::string err = "no address";
		for (addrinfo *a = res; a && listen_fd_ < 0; a = a->ai_next) {
			const int fd =
				socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC,
				       a->ai_protocol);
			if (fd < 0) {
				err = std::strerror(errno);
				continue;
			}
			const int one = 1;
			setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
			if (bind(fd, a->ai_addr, a->ai_addrlen) != 0 || ::listen(fd, 64) != 0) {
				err = std::strerror(errno);
				close(fd);
				continue;
			}
			listen_fd_ = fd;
			loopback_ = is_loopback(a->ai_addr);
		}
		freeaddrinfo(res);
		if (listen_fd_ < 0) {
			throw std::runtime_error("--listen " + o.listen + ": " + err);
		}
		sockaddr_storage ss{};
		socklen_t len = sizeof(ss);
		getsockname(listen_fd_, reinterpret_cast<sockaddr *>(&ss), &len);
		port_ = ntohs(ss.ss_family == AF_INET6
				      ? reinterpret_cast<sockaddr_in6 *>(&ss)->sin6_port
				      : reinterpret_cast<sockaddr_in *>(&ss)->sin_port);
		wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
		if (wake_fd_ < 0) {
			throw std::runtime_error(std::string("eventfd: ") + std::strerror(errno));
		}

		service::MqttOptions mo;
		std::string mport;
		service::split_host_port(o.mqtt, mo.host, mport);
		char *end = nullptr;
		const long p = std::strtol(mport.c_str(), &end, 10);
		if (*end || p < 1 || p > 65535) {
			throw std::runtime_error("--mqtt " + o.mqtt + ": bad port");
		}
		mo.port = static_cast<int>(p);
		char h[64] = {};
		gethostname(h, sizeof(h) - 1);
		mo.client_id =
			std::string("lodestone-console-") + h + "-" + std::to_string(getpid());
		mo.ca_file = o.ca_file;
		mo.cert_file = o.cert_file;
		mo.key_file = o.key_file;
		mo.username = o.username;
		mo.password = o.password;
		mqtt_ = std::make_unique<service::Mqtt>(
			mo, [] {},
			[this](const std::string &t, const std::vector<std::uint8_t> &pl) {
				{
					std::lock_guard<std::mutex> l(mu_);
					if (queue_.size() >= kMaxQueue) {
						queue_dropped_++;
						return;
					}
					queue_.emplace_back(t, pl);
				}
				const std::uint64_t one = 1;
				(void)!::write(wake_fd_, &one, sizeof(one));
			});
		mqtt_->subscribe(o.prefix + "/#", 0);
		if (!o.gateway.empty()) {
			editor_ = std::make_unique<Editor>(o_, [this] {
				const std::uint64_t one = 1;
				(void)!::write(wake_fd_, &one, sizeof(one));
			});
		}
	}

	~Console()
	{
		editor_.reset();
		mqtt_->stop();
		for (auto &c : clients_) {
			close(c->fd);
		}
		close(listen_fd_);
		close(wake_fd_);
	}

	int run()
	{
		started_ = mono_s();
		mqtt_->start();
		if (!o_.quiet) {
			std::string host, port;
			service::split_host_port(o_.listen, host, port);
			if (host.find(':') != std::string::npos) {
				host = "[" + host + "]";
			}
			std::fprintf(
				stderr,
				"lodestone console: http://%s:%u/ (broker %s, topics %s/#%s%s)\n",
				host.empty() ? "0.0.0.0" : host.c_str(), port_, o_.mqtt.c_str(),
				o_.prefix.c_str(),
				editor_ ? "; content edits through the gateway " : "",
				editor_ ? o_.gateway.c_str() : "");
		}
		double last_map = 0, last_console = 0;
		while (!g_stop) {
			const double now = mono_s();
			if (o_.seconds > 0 && now - started_ >= o_.seconds) {
				break;
			}
			std::vector<pollfd> p;
			p.push_back({listen_fd_, POLLIN, 0});
			p.push_back({wake_fd_, POLLIN, 0});
			for (auto &c : clients_) {
				short ev =
					POLLIN; // a request, a hang-up, or what a lingering peer sends
				if (c->out.size() > c->out_off) {
					ev |= POLLOUT;
				}
				p.push_back({c->fd, ev, 0});
			}
			const int n = poll(p.data(), p.size(), 100);
			if (n < 0 && errno != EINTR) {
				std::fprintf(stderr, "lodestone console: poll: %s\n",
					     std::strerror(errno));
				return 1;
			}
			if (n > 0) {
				if (p[0].revents & POLLIN) {
					accept_all();
				}
				if (p[1].revents & POLLIN) {
					std::uint64_t v;
					while (::read(wake_fd_, &v, sizeof(v)) > 0) {
					}
				}
				for (std::size_t i = 2; i < p.size(); i++) {
					Client &c = *clients_[i - 2];
					if (p[i].revents & (POLLIN | POLLHUP | POLLERR)) {
						on_readable(c);
					}
					if (c.fd >= 0 && (p[i].revents & POLLOUT)) {
						flush(c);
					}
				}
			}
			drain();
			answer_edits();
			const double t = mono_s();
			if (map_dirty_ && t - last_map >= kMapEvery_s) {
				last_map = t;
				map_dirty_ = false;
				broadcast("map", model_.map_json(wall_us()));
			}
			if (t - last_console >= kConsoleEvery_s) {
				last_console = t;
				broadcast("console", console_json(t));
			}
			for (auto &c : clients_) {
				if (c->fd < 0) {
					continue;
				}
				if (c->lingering) {
					if (t - c->since > kLinger_s) {
						drop(*c);
					}
				} else if (c->closing && t - c->since > kAnswerTimeout_s) {
					drop(*c); // an answer the peer does not read
				} else if (c->edit != 0) {
					if (t - c->since > kEditWait_s) {
						c->edit = 0;
						respond(*c, 504, "Gateway Timeout",
							"application/json",
							"{\"ok\":false,\"error\":\"timeout\","
							"\"text\":"
							"\"edits are queued behind a slow "
							"gateway\"}",
							false);
					}
				} else if (!c->stream && !c->closing &&
					   t - c->since > kHeadTimeout_s) {
					bad_requests_++;
					drop(*c); // a request head that never ends
				} else if (c->stream && t - c->last_sent > kKeepalive_s) {
					queue(*c, ": keepalive\n\n");
				}
			}
			std::erase_if(clients_, [](const auto &c) { return c->fd < 0; });
		}
		const double t = mono_s();
		if (!o_.snapshot.empty()) {
			write_snapshot(o_.snapshot, state_json(t));
		}
		if (!o_.snapshot_html.empty()) {
			write_snapshot(o_.snapshot_html, snapshot_page(state_json(t)));
		}
		if (!o_.quiet) {
			std::fprintf(
				stderr,
				"lodestone console: %llu messages (%llu malformed, %llu dropped), "
				"%llu HTTP requests (%llu bad)\n",
				static_cast<unsigned long long>(model_.messages()),
				static_cast<unsigned long long>(model_.malformed()), dropped(),
				static_cast<unsigned long long>(requests_),
				static_cast<unsigned long long>(bad_requests_));
		}
		return 0;
	}

      private:
	static bool is_loopback(const sockaddr *a)
	{
		if (a->sa_family == AF_INET) {
			const auto *s = reinterpret_cast<const sockaddr_in *>(a);
			return (ntohl(s->sin_addr.s_addr) >> 24) == 127;
		}
		if (a->sa_family == AF_INET6) {
			const auto *s = reinterpret_cast<const sockaddr_in6 *>(a);
			return IN6_IS_ADDR_LOOPBACK(&s->sin6_addr);
		}
		return false;
	}

	void drain()
	{
		std::deque<std::pair<std::string, std::vector<std::uint8_t>>> q;
		{
			std::lock_guard<std::mutex> l(mu_);
			q.swap(queue_);
		}
		const double now = mono_s();
		for (auto &[topic, payload] : q) {
			switch (model_.apply(topic, payload, now)) {
			case Model::Kind::json:
				broadcast("msg", model_.msg_json(topic));
				break;
			case Model::Kind::map:
				map_dirty_ = true;
				break;
			case Model::Kind::malformed:
				if (!o_.quiet && model_.malformed() <= 10) {
					std::fprintf(stderr, "lodestone console: skipped %s\n",
						     model_.last_malformed().c_str());
				}
				break;
			default:
				break;
			}
		}
	}

	unsigned long long dropped() const
	{
		return static_cast<unsigned long long>(model_.dropped()) + queue_dropped_.load();
	}

	std::string console_json(double now) const
	{
		char b[768];
		std::snprintf(b, sizeof(b),
			      "{\"prefix\":%s,\"broker\":%s,\"connected\":%s,\"messages\":%llu,"
			      "\"malformed\":%llu,\"dropped\":%llu,\"topics\":%zu,\"segments\":%zu,"
			      "\"clients\":%zu,\"http_requests\":%llu,\"http_bad\":%llu,"
			      "\"slow_clients\":%llu,\"uptime_s\":%.1f,\"edit\":%s,"
			      "\"gateway_connected\":%s,\"edits_accepted\":%llu,"
			      "\"edits_refused\":%llu}",
			      json_string(o_.prefix).c_str(), json_string(o_.mqtt).c_str(),
			      mqtt_->connected() ? "true" : "false",
			      static_cast<unsigned long long>(model_.messages()),
			      static_cast<unsigned long long>(model_.malformed()), dropped(),
			      model_.topics(), model_.segments(), streams(),
			      static_cast<unsigned long long>(requests_),
			      static_cast<unsigned long long>(bad_requests_),
			      static_cast<unsigned long long>(slow_clients_), now - started_,
			      editor_ ? "true" : "false",
			      editor_ && editor_->connected() ? "true" : "false",
			      static_cast<unsigned long long>(editor_ ? editor_->accepted() : 0),
			      static_cast<unsigned long long>(editor_ ? editor_->refused() : 0));
		return b;
	}

	std::string state_json(double now) const
	{
		return "{\"console\":" + console_json(now) + "," +
		       model_.topics_json(now, wall_us()) + "}";
	}

	std::size_t streams() const
	{
		std::size_t n = 0;
		for (const auto &c : clients_) {
			n += c->fd >= 0 && c->stream;
		}
		return n;
	}

	static void write_snapshot(const std::string &path, const std::string &s)
	{
		const std::string tmp = path + ".tmp";
		FILE *f = std::fopen(tmp.c_str(), "w");
		if (!f || std::fwrite(s.data(), 1, s.size(), f) != s.size() ||
		    std::fflush(f) != 0 || fsync(fileno(f)) != 0) {
			if (f) {
				std::fclose(f);
			}
			throw std::runtime_error("--snapshot " + path + ": cannot write");
		}
		std::fclose(f);
		if (std::rename(tmp.c_str(), path.c_str()) != 0) {
			throw std::runtime_error("--snapshot " + path + ": " +
						 std::strerror(errno));
		}
	}

	void accept_all()
	{
		for (;;) {
			const int fd =
				accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
			if (fd < 0) {
				return; // EAGAIN, or a transient error: the next poll tries again
			}
			if (clients_.size() >= kMaxClients) {
				static const char busy[] =
					"HTTP/1.1 503 Service Unavailable\r\n"
					"Content-Length: 0\r\nConnection: close\r\n\r\n";
				(void)!::send(fd, busy, sizeof(busy) - 1, MSG_NOSIGNAL);
				close(fd);
				bad_requests_++;
				continue;
			}
			auto c = std::make_unique<Client>();
			c->fd = fd;
			c->since = c->last_sent = mono_s();
			clients_.push_back(std::move(c));
		}
	}

	void on_readable(Client &c)
	{
		char b[4096];
		for (;;) {
			const ssize_t n = recv(c.fd, b, sizeof(b), 0);
			if (n == 0 ||
			    (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
				drop(c);
				return;
			}
			if (n < 0) {
				return;
			}
			if (c.stream || c.closing || c.edit != 0) {
				continue; // nothing more is read from a stream or an answered request
			}
			c.in.append(b, static_cast<std::size_t>(n));
			const auto end = c.in.find("\r\n\r\n");
			if (end == std::string::npos ? c.in.size() > kMaxHead : end > kMaxHead) {
				respond(c, 431, "Request Header Fields Too Large", "text/plain",
					"request head longer than 8192 bytes\n", false);
			} else if (end != std::string::npos) {
				const std::string head = c.in.substr(0, end);
				long long len = 0;
				if (head.compare(0, 5, "POST ") == 0) {
					len = content_length(head);
				}
				if (len < 0) {
					respond(c, 411, "Length Required", "text/plain",
						"a POST needs a Content-Length (a number; not "
						"chunked)\n",
						false);
				} else if (len > static_cast<long long>(kMaxBody)) {
					respond(c, 413, "Content Too Large", "text/plain",
						"a form longer than 4096 bytes\n", false);
				} else if (c.in.size() - end - 4 < static_cast<std::size_t>(len)) {
					continue; // the rest of the body
				} else {
					request(c, head,
						c.in.substr(end + 4,
							    static_cast<std::size_t>(len)));
				}
			}
			if (c.closing || c.stream || c.edit != 0) {
				c.in.clear();
			}
		}
	}

	// Content-Length of a request head: 0 when absent (no body), -1 when not a number or
	// when the body comes chunked (not taken here)
	static long long content_length(const std::string &head)
	{
		if (!header(head, "transfer-encoding").empty()) {
			return -1;
		}
		const std::string v = header(head, "content-length");
		if (v.empty()) {
			return 0;
		}
		if (v.size() > 12 || v.find_first_not_of("0123456789") != std::string::npos) {
			return -1;
		}
		return std::stoll(v);
	}

	// a header's value (trimmed), nullopt when absent
	static std::optional<std::string> find_header(const std::string &head, const char *name)
	{
		const std::size_t nl = std::strlen(name);
		std::size_t at = 0;
		while ((at = head.find("\r\n", at)) != std::string::npos) {
			at += 2;
			if (strncasecmp(head.c_str() + at, name, nl) != 0 || head[at + nl] != ':') {
				continue;
			}
			std::string v =
				head.substr(at + nl + 1, head.find("\r\n", at) - at - nl - 1);
			v.erase(0, v.find_first_not_of(" \t"));
			v.erase(v.find_last_not_of(" \t") + 1);
			return v;
		}
		return std::nullopt;
	}
	static std::string header(const std::string &head, const char *name)
	{
		return find_header(head, name).value_or("");
	}

	void request(Client &c, const std::string &head, const std::string &body)
	{
		requests_++;
		const auto eol = head.find("\r\n");
		const std::string line = head.substr(0, eol);
		const auto sp1 = line.find(' '), sp2 = line.rfind(' ');
		if (sp1 == std::string::npos || sp2 == sp1 ||
		    line.compare(sp2 + 1, 7, "HTTP/1.") != 0) {
			respond(c, 400, "Bad Request", "text/plain", "bad request line\n", false);
			return;
		}
		const std::string method = line.substr(0, sp1);
		std::string target = line.substr(sp1 + 1, sp2 - sp1 - 1);
		const bool head_only = method == "HEAD";
		const bool edit = target.substr(0, target.find('?')) == "/api/content";
		if (edit && method != "POST") {
			respond(c, 405, "Method Not Allowed", "text/plain", "POST only\n",
				head_only, "Allow: POST\r\n");
			return;
		}
		if (!edit && method != "GET" && !head_only) {
			respond(c, 405, "Method Not Allowed", "text/plain", "GET or HEAD only\n",
				false, "Allow: GET, HEAD\r\n");
			return;
		}
		if (loopback_ && !host_is_local(head)) {
			// bound to loopback: a page elsewhere must not read it through a name that
			// resolves here (DNS rebinding)
			respond(c, 421, "Misdirected Request", "text/plain",
				"this console answers to localhost only\n", head_only);
			return;
		}
		target = target.substr(0, target.find('?'));
		const double now = mono_s();
		if (edit) {
			edit_request(c, head, body);
		} else if (target == "/" || target == "/index.html") {
			respond(c, 200, "OK", "text/html; charset=utf-8", kConsolePage, head_only);
		} else if (target == "/api/state") {
			respond(c, 200, "OK", "application/json", state_json(now), head_only);
		} else if (target == "/api/events") {
			std::string h = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\n"
					"Cache-Control: no-store\r\nConnection: close\r\n"
					"X-Content-Type-Options: nosniff\r\n\r\n";
			if (head_only) {
				c.closing = true;
				queue(c, h);
				return;
			}
			queue(c, h);
			c.stream = true;
			queue(c, "retry: 2000\n" + event("state", state_json(now)));
		} else {
			respond(c, 404, "Not Found", "text/plain", "no such page: " + target + "\n",
				head_only);
		}
	}

	// POST /api/content: a form (id, version, x, y, z, qw, qx, qy, qz, payload, delete) that
	// the Editor sends to the gateway as a ContentAnchor; the answer waits for its verdict.
	void edit_request(Client &c, const std::string &head, const std::string &body)
	{
		auto refuse = [&](int code, const char *reason, const char *what,
				  const std::string &text, const char *extra = "") {
			respond(c, code, reason, "application/json",
				std::string("{\"ok\":false,\"error\":\"") + what +
					"\",\"text\":" + json_string(text) + "}",
				false, extra);
		};
		if (!editor_) {
			refuse(403, "Forbidden", "read_only",
			       "this console only shows: start it with --gateway HOST:PORT --token "
			       "T "
			       "to edit content");
			return;
		}
		const std::string auth = header(head, "authorization");
		const std::string want = "Bearer " + o_.token;
		unsigned diff = auth.size() != want.size();
		for (std::size_t i = 0; i < auth.size() && i < want.size(); i++) {
			diff |= static_cast<unsigned char>(auth[i] ^ want[i]);
		}
		if (diff != 0) {
			refuse(401, "Unauthorized", "token",
			       "an edit needs the console's token (Authorization: Bearer TOKEN)",
			       "WWW-Authenticate: Bearer\r\n");
			return;
		}
		std::map<std::string, std::string> f;
		if (!parse_form(body, f)) {
			refuse(400, "Bad Request", "form",
			       "not a form (application/x-www-form-urlencoded, each name once)");
			return;
		}
		EditJob j;
		lsc_anchor &a = j.anchor;
		a.orientation[0] = 1;
		std::string why;
		auto number = [&](const char *k, double lo, double hi, double &v) {
			const auto it = f.find(k);
			if (it == f.end()) {
				return true;
			}
			char *e = nullptr;
			v = std::strtod(it->second.c_str(), &e);
			if (it->second.empty() || *e != '\0' || !(v >= lo && v <= hi)) {
				why = std::string(k) + ": expected a number in [" +
				      format_config_number(lo) + ", " + format_config_number(hi) +
				      "], got '" + it->second + "'";
				return false;
			}
			return true;
		};
		double version = 0, del = 0, pos[3] = {NAN, NAN, NAN}, q[4] = {1, 0, 0, 0};
		const char *const qk[4] = {"qw", "qx", "qy", "qz"};
		bool ok = number("version", 0, 4294967295.0, version) &&
			  number("delete", 0, 1, del) && number("x", -1e4, 1e4, pos[0]) &&
			  number("y", -1e4, 1e4, pos[1]) && number("z", -1e4, 1e4, pos[2]);
		for (int i = 0; ok && i < 4; i++) {
			ok = number(qk[i], -1, 1, q[i]);
		}
		for (const auto &field : f) {
			const std::string &k = field.first;
			static const char *const known[] = {"id", "version", "delete", "x",
							    "y",  "z",       "qw",     "qx",
							    "qy", "qz",      "payload"};
			if (ok && std::none_of(std::begin(known), std::end(known),
					       [&](const char *n) { return k == n; })) {
				ok = false;
				why = "no field '" + k + "'";
			}
		}
		std::string id = f.count("id") ? f["id"] : "";
		if (ok && id.size() > sizeof(a.id) - 1) {
			ok = false;
			why = "id: at most 36 characters";
		}
		if (ok &&
		    id.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
					 "0123456789-_.:") != std::string::npos) {
			ok = false;
			why = "id: letters, digits and -_.: only";
		}
		if (ok && version != std::floor(version)) {
			ok = false;
			why = "version: expected an integer";
		}
		if (ok && del == 0 &&
		    !(std::isfinite(pos[0]) && std::isfinite(pos[1]) && std::isfinite(pos[2]))) {
			ok = false;
			why = "x, y and z: an anchor needs a position (in the beacon frame, "
			      "metres)";
		}
		const std::string payload = f.count("payload") ? f["payload"] : "";
		if (ok && payload.size() > sizeof(a.payload)) {
			ok = false;
			why = "payload: at most 256 bytes";
		}
		if (ok && id.empty() && version != 0) {
			ok = false;
			why = "version: an edit names the anchor it changes (id)";
		}
		if (!ok) {
			refuse(400, "Bad Request", "invalid", why);
			return;
		}
		if (id.empty()) {
			// a new anchor: named here, so that the gateway's answer can be told by its id
			std::random_device rd;
			static const char hex[] = "0123456789abcdef";
			for (int i = 0; i < 32; i++) {
				id += hex[rd() & 15u];
			}
		}
		std::memcpy(a.id, id.c_str(), id.size() + 1);
		for (int i = 0; i < 3; i++) {
			a.position[i] = std::isfinite(pos[i]) ? static_cast<float>(pos[i]) : 0.0f;
		}
		for (int i = 0; i < 4; i++) {
			a.orientation[i] = static_cast<float>(q[i]);
		}
		std::memcpy(a.payload, payload.data(), payload.size());
		a.payload_len = payload.size();
		a.version = static_cast<std::uint32_t>(version);
		a.deleted = del != 0;
		j.request = ++edit_requests_;
		if (!editor_->submit(j)) {
			refuse(503, "Service Unavailable", "busy", "16 edits are already waiting",
			       "Retry-After: 1\r\n");
			return;
		}
		c.edit = j.request;
		c.since = mono_s();
	}

	void answer_edits()
	{
		if (!editor_) {
			return;
		}
		for (auto &a : editor_->answers()) {
			for (auto &c : clients_) {
				if (c->fd >= 0 && c->edit == a.request) {
					c->edit = 0;
					respond(*c, a.code, a.reason, "application/json", a.body,
						false);
				}
			}
		}
	}

	static bool host_is_local(const std::string &head)
	{
		const auto h = find_header(head, "host");
		if (!h) {
			return true; // HTTP/1.0 without Host: no name to have been rebound
		}
		std::string name = *h;
		if (!h->empty() && (*h)[0] == '[') {
			name = h->substr(0, h->find(']') + 1);
		} else if (h->find(':') != std::string::npos) {
			name = h->substr(0, h->find(':'));
		}
		return name == "localhost" || name == "[::1]" || name.compare(0, 4, "127.") == 0;
	}

	void respond(Client &c, int code, const char *reason, const char *type,
		     const std::string &body, bool head_only, const char *extra = "")
	{
		if (code >= 400) {
			bad_requests_++;
		}
		char h[512];
		std::snprintf(h, sizeof(h),
			      "HTTP/1.1 %d %s\r\nContent-Type: %s\r\nContent-Length: %zu\r\n"
			      "Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n"
			      "Content-Security-Policy: default-src 'self'; style-src 'self' "
			      "'unsafe-inline'; script-src 'self' 'unsafe-inline'\r\n"
			      "%sConnection: close\r\n\r\n",
			      code, reason, type, body.size(), extra);
		c.closing = true; // before the write: a flush that empties the output closes
		queue(c, head_only ? std::string(h) : h + body);
	}

	static std::string event(const char *name, const std::string &data)
	{
		// data is one line of JSON (the Model's output and payloads that passed json_valid
		// can still hold raw newlines between tokens: split them into data: lines)
		std::string o = std::string("event: ") + name + "\n";
		std::size_t at = 0;
		for (;;) {
			const auto nl = data.find_first_of("\r\n", at);
			o += "data: " + data.substr(at, nl == std::string::npos ? nl : nl - at) +
			     "\n";
			if (nl == std::string::npos) {
				break;
			}
			at = nl + 1;
		}
		return o + "\n";
	}

	void broadcast(const char *name, const std::string &data)
	{
		std::string e;
		for (auto &c : clients_) {
			if (c->fd >= 0 && c->stream) {
				if (e.empty()) {
					e = event(name, data);
				}
				queue(*c, e);
			}
		}
	}

	void queue(Client &c, const std::string &s)
	{
		if (c.fd < 0) {
			return;
		}
		if (c.out.size() - c.out_off + s.size() > kMaxOut) {
			slow_clients_++;
			drop(c); // a page that stopped reading: it reconnects and gets the state anew
			return;
		}
		c.out += s;
		c.last_sent = mono_s();
		flush(c);
	}

	void flush(Client &c)
	{
		while (c.fd >= 0 && c.out_off < c.out.size()) {
			const ssize_t n = ::send(c.fd, c.out.data() + c.out_off,
						 c.out.size() - c.out_off, MSG_NOSIGNAL);
			if (n < 0) {
				if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
					break;
				}
				drop(c);
				return;
			}
			c.out_off += static_cast<std::size_t>(n);
		}
		if (c.out_off == c.out.size()) {
			c.out.clear();
			c.out_off = 0;
			if (c.closing && !c.lingering) {
				// half-close, then read until the peer closes (at most kLinger_s): closing
				// with request bytes unread would reset the connection, and the peer could
				// lose the answer before reading it
				shutdown(c.fd, SHUT_WR);
				c.lingering = true;
				c.since = mono_s();
			}
		} else if (c.out_off > (1u << 20)) {
			c.out.erase(0, c.out_off);
			c.out_off = 0;
		}
	}

	static void drop(Client &c)
	{
		if (c.fd >= 0) {
			close(c.fd);
			c.fd = -1;
		}
	}

	ConsoleOptions o_;
	Model model_;
	std::unique_ptr<service::Mqtt> mqtt_;
	int listen_fd_ = -1, wake_fd_ = -1;
	unsigned port_ = 0;
	bool loopback_ = false;
	std::vector<std::unique_ptr<Client>> clients_;
	std::mutex mu_;
	std::deque<std::pair<std::string, std::vector<std::uint8_t>>> queue_;
	std::atomic<std::uint64_t> queue_dropped_{0}; // counted on the MQTT thread
	bool map_dirty_ = false;
	std::unique_ptr<Editor> editor_;
	std::uint64_t edit_requests_ = 0;
	double started_ = 0;
	std::uint64_t requests_ = 0, bad_requests_ = 0, slow_clients_ = 0;
};

} // namespace

int run_console(const ConsoleOptions &opt)
{
	service::set_log_program("lodestone console");
	service::set_log_level(opt.quiet ? 0 : 1);
	struct sigaction sa {
	};
	sa.sa_handler = on_signal;
	sigaction(SIGINT, &sa, nullptr);
	sigaction(SIGTERM, &sa, nullptr);
	signal(SIGPIPE, SIG_IGN);
	Console c(opt);
	return c.run();
}

} // namespace lodestone::console
