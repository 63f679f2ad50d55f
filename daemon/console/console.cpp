// SPDX-License-Identifier: BSD-3-Clause
//
// `lodestone console`: libmosquitto's network thread hands every message to a bounded queue
// and wakes the one poll loop here, which applies it to the Model and tells the page's event
// streams. HTTP is served by the same loop: non-blocking sockets, a bounded request head, a
// bounded output per client (a stream that does not read is closed, not waited for).
#include <arpa/inet.h>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fcntl.h>
#include <memory>
#include <mutex>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdexcept>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include "console/console.hpp"
#include "service/host_port.hpp"
#include "service/log.hpp"
#include "service/mqtt.hpp"

namespace lodestone::console
{

namespace
{

constexpr std::size_t kMaxHead = 8192;    // request line and headers
constexpr std::size_t kMaxOut = 8u << 20; // queued for one client
constexpr std::size_t kMaxClients = 64;
constexpr std::size_t kMaxQueue = 20000; // messages waiting for the loop
constexpr double kHeadTimeout_s = 10;    // to send a whole request head
constexpr double kAnswerTimeout_s = 30;  // for the peer to read an answer
constexpr double kLinger_s = 2;          // after the answer, for the peer to close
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
};

class Console
{
      public:
	explicit Console(const ConsoleOptions &o) : o_(o), model_(o.prefix, o.cell_m)
	{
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
	}

	~Console()
	{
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
			std::fprintf(stderr,
				     "lodestone console: http://%s:%u/ (broker %s, topics %s/#)\n",
				     host.empty() ? "0.0.0.0" : host.c_str(), port_,
				     o_.mqtt.c_str(), o_.prefix.c_str());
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
			const double t = mono_s();
			if (map_dirty_ && t - last_map >= kMapEvery_s) {
				last_map = t;
				map_dirty_ = false;
				broadcast("map", model_.map_json());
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
		char b[512];
		std::snprintf(b, sizeof(b),
			      "{\"prefix\":%s,\"broker\":%s,\"connected\":%s,\"messages\":%llu,"
			      "\"malformed\":%llu,\"dropped\":%llu,\"topics\":%zu,\"segments\":%zu,"
			      "\"clients\":%zu,\"http_requests\":%llu,\"http_bad\":%llu,"
			      "\"slow_clients\":%llu,\"uptime_s\":%.1f}",
			      json_string(o_.prefix).c_str(), json_string(o_.mqtt).c_str(),
			      mqtt_->connected() ? "true" : "false",
			      static_cast<unsigned long long>(model_.messages()),
			      static_cast<unsigned long long>(model_.malformed()), dropped(),
			      model_.topics(), model_.segments(), streams(),
			      static_cast<unsigned long long>(requests_),
			      static_cast<unsigned long long>(bad_requests_),
			      static_cast<unsigned long long>(slow_clients_), now - started_);
		return b;
	}

	std::string state_json(double now) const
	{
		return "{\"console\":" + console_json(now) + "," + model_.topics_json(now) + "}";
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
			if (c.stream || c.closing) {
				continue; // nothing more is read from a stream or an answered request
			}
			c.in.append(b, static_cast<std::size_t>(n));
			const auto end = c.in.find("\r\n\r\n");
			if (end == std::string::npos ? c.in.size() > kMaxHead : end > kMaxHead) {
				respond(c, 431, "Request Header Fields Too Large", "text/plain",
					"request head longer than 8192 bytes\n", false);
			} else if (end != std::string::npos) {
				request(c, c.in.substr(0, end));
			}
			if (c.closing || c.stream) {
				c.in.clear();
			}
		}
	}

	void request(Client &c, const std::string &head)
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
		if (method != "GET" && !head_only) {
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
		if (target == "/" || target == "/index.html") {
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

	static bool host_is_local(const std::string &head)
	{
		std::size_t at = 0;
		while ((at = head.find("\r\n", at)) != std::string::npos) {
			at += 2;
			if (strncasecmp(head.c_str() + at, "host:", 5) != 0) {
				continue;
			}
			std::string h = head.substr(at + 5, head.find("\r\n", at) - at - 5);
			h.erase(0, h.find_first_not_of(" \t"));
			h.erase(h.find_last_not_of(" \t") + 1);
			std::string name = h;
			if (!h.empty() && h[0] == '[') {
				name = h.substr(0, h.find(']') + 1);
			} else if (h.find(':') != std::string::npos) {
				name = h.substr(0, h.find(':'));
			}
			return name == "localhost" || name == "[::1]" ||
			       name.compare(0, 4, "127.") == 0;
		}
		return true; // HTTP/1.0 without Host: no name to have been rebound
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
