// SPDX-License-Identifier: BSD-3-Clause
//
// Server: lodestoned's I/O thread and everything it wires together.
//
// Threads and queues:
//   I/O thread (this, one epoll loop): accepts, reads and decodes frames (LinkIn), checks
//     Hello tokens against the store, applies content edits (ContentBook), answers stats,
//     pushes each vio/mag/range input into its session's bounded ring, and writes poses,
//     content and errors back. Every connection has a bounded output buffer; a phone that
//     does not read loses poses (counted in messages_dropped_queue), never anyone else's.
//     A session whose ring is full pauses its connection (TCP backpressure on that phone
//     only) until its worker drained half of it.
//   N workers (Worker): the filters, `workers` threads, each with its share of the sessions.
//   map thread (MapService): the crowd-sourced map.
//   store writer (StoreWriter): every write to SQLite, batched per `store.flush_ms`.
//   MQTT network thread (libmosquitto), when --mqtt is given.
// No thread blocks another: the rings are lock-free SPSC; the map, writer and MQTT queues are
// short critical sections.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "service/config.hpp"
#include "service/hw_links.hpp"
#include "service/map_service.hpp"
#include "service/mqtt.hpp"
#include "service/session_state.hpp"
#include "service/store_writer.hpp"
#include "service/tls.hpp"
#include "service/worker.hpp"
#include "session/content_book.hpp"
#include "session/link.hpp"
#include "store/store.hpp"

namespace lodestone::service
{

struct ServerOptions {
	std::string listen; ///< HOST:PORT
	std::string store;  ///< FILE.db, created if missing
	std::string mqtt;   ///< HOST:PORT, empty: no MQTT
};

class Server
{
      public:
	/// Opens the store, binds the listener, starts the threads. Precondition: SIGTERM and
	/// SIGINT are blocked in the calling thread (so every thread started here inherits the
	/// mask and the signals reach the I/O thread's signalfd). @throws std::runtime_error
	Server(const ServiceConfig &cfg, const ServerOptions &opt);
	~Server();
	Server(const Server &) = delete;
	Server &operator=(const Server &) = delete;

	/// Serve until SIGTERM or SIGINT. @return the process exit status
	int run();

	struct Conn;

      private:
	void accept_all();
	void on_readable(Conn &c);
	void on_writable(Conn &c);
	bool feed(Conn &c, const std::uint8_t *p, std::size_t n);
	bool on_frame(Conn &c, int verdict, const ls_envelope &env);
	bool on_hello(Conn &c, const ls_envelope &env);
	bool on_input(Conn &c, const ls_envelope &env);
	void on_content(Conn &c, const ls_envelope &env);
	void on_stats_request(Conn &c, const ls_envelope &env);
	void on_beacon_health(Conn &c, const ls_envelope &env);
	void on_beacon_info(Conn &c, const ls_envelope &env);
	void record_beacon_health(const lodestone_v1_BeaconHealth &h);
	void on_hid_range(const lodestone_v1_RangeReport &r);
	void start_hw_links();
	void push_beacon_configs();
	bool rate_ok(Conn &c);
	void drain_workers();
	void on_out(const OutSlot &o);
	void resume(Conn &c);
	void drain_tasks();
	void tick();

	void send(Conn &c, ls_envelope &env, bool droppable);
	void send_error(Conn &c, int code, const std::string &text, std::uint32_t ref_seq);
	void flush(Conn &c);
	void close_conn(Conn &c, const char *why);
	void close_after_flush(Conn &c);
	void arm(Conn &c);
	Conn *conn(std::uint64_t id);

	void broadcast_content(const lodestone_v1_ContentAnchor &a);
	void publish_content(const lodestone_v1_ContentAnchor &a, bool sync);
	void publish_device_stats(Conn &c);
	void publish_gateway_stats();
	void publish_session_state(const Session &s, const char *state);
	void on_mqtt_connected();
	void on_mqtt_message(const std::string &topic, const std::vector<std::uint8_t> &p);
	void on_mqtt_map(const std::string &topic, const std::vector<std::uint8_t> &p);
	void on_mqtt_calibrations(const std::string &topic, const std::vector<std::uint8_t> &p);
	void reload_beacons();
	void publish_beacon_infos(bool all);
	void poll_revocations();
	void end_session(const std::shared_ptr<Session> &s);
	std::string topic(const std::string &rest) const;
	std::string map_version_json(std::uint64_t version, std::size_t cells,
				     double total_weight) const;

	ServiceConfig cfg_;
	ServerOptions opt_;
	std::string gateway_;
	std::unique_ptr<store::Store> read_; // the I/O thread's read connection
	std::unique_ptr<StoreWriter> writer_;
	std::unique_ptr<MapService> map_;
	std::vector<std::unique_ptr<Worker>> workers_;
	std::unique_ptr<TlsContext> tls_;
	std::unique_ptr<Mqtt> mqtt_;
	session::ContentBook content_;
	std::vector<BeaconPos> beacons_;
	std::vector<lodestone_v1_BeaconInfo> beacon_infos_; ///< the store's, as last loaded
	std::unique_ptr<HwLinks> hw_;                       ///< USB bridge, HID tag, CAN gateway
	std::vector<lodestone_v1_BeaconConfig> pushed_;     ///< configs last handed to CAN
	std::map<std::uint32_t, std::string> beacon_pub_;   ///< beacon/ID/info last published

	int listen_fd_ = -1, epoll_fd_ = -1, signal_fd_ = -1, wake_fd_ = -1;
	std::uint64_t next_conn_ = 1, next_session_ = 1, session_reserved_ = 0;
	std::unordered_map<std::uint64_t, std::unique_ptr<Conn>> conns_;
	std::unordered_map<std::string, std::shared_ptr<Session>> by_device_;
	std::unordered_map<std::uint64_t, std::shared_ptr<Session>> by_id_;
	std::unordered_map<std::uint64_t, std::uint64_t> mqtt_pose_us_; // session -> last publish
	std::unordered_map<std::uint64_t, std::uint64_t> idle_since_;   // session -> disconnected
	std::vector<Conn *> dirty_;
	std::vector<Worker *> woken_; ///< workers with new input this turn
	std::vector<std::uint64_t> to_close_;

	std::mutex task_mu_;
	std::deque<std::pair<std::string, std::vector<std::uint8_t>>> mqtt_in_;
	bool mqtt_connected_event_ = false;
	std::uint64_t map_sync_in_ = 0, map_sync_echoes_ = 0, map_sync_bad_ = 0;
	/// After a connect, for mqtt.sync_settle_s: the broker's retained copies of our own
	/// states are collected, then only what it lacks is republished.
	bool sync_settling_ = false;
	std::uint64_t sync_settle_until_us_ = 0;
	MapService::BrokerHolds sync_held_;
	std::deque<lodestone_v1_RangeReport> hid_in_;     ///< from the HID thread (task_mu_)
	std::deque<lodestone_v1_BeaconHealth> health_in_; ///< from the CAN thread (task_mu_)
	std::uint64_t hid_ranges_ = 0, hid_no_session_ = 0, hid_dropped_ = 0, can_healths_ = 0;

	std::uint64_t last_tick_us_ = 0, last_stats_us_ = 0, last_gw_stats_us_ = 0,
		      last_beacons_us_ = 0, last_revoke_poll_us_ = 0, revoke_seen_us_ = 0;
	std::uint64_t started_us_ = 0;
	// totals
	std::uint64_t accepted_ = 0, refused_ = 0, auth_failures_ = 0, inputs_ = 0, poses_ = 0;
	lodestone_v1_LinkStats closed_stats_{}; ///< counters of closed connections
};

} // namespace lodestone::service
