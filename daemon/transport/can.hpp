// SPDX-License-Identifier: BSD-3-Clause
//
// CanGateway: the gateway's side of the beacons' wired CAN backbone (proto/PROTOCOL.md "CAN
// backbone"). One Linux CAN_ISOTP socket per beacon (rx 0x600 + id, tx 0x700 + id) carries
// Envelope{beacon_health} in and Envelope{beacon_config} out; a CAN_RAW socket watches the
// controller's error frames (bus-off, controller problems) and, with `discover`, the first
// frame of beacons not configured yet (their first health message is lost; the next one
// arrives over the new ISO-TP socket).
//
// Health table: per beacon the last BeaconHealth, when it came (message time of the gateway's
// clock, now_us), the config version it reports, and the config pushed to it. A pushed config
// is sent again every `config_retry_ms` until the beacon's health echoes its config_version.
//
// Faults: bus-off (CAN_ERR_BUSOFF), an interface that goes down or disappears, and failed
// ISO-TP transfers close every socket, count the fault, mark the bus, and reopen once a
// second; the health table survives (stale entries show by their age). Nothing on the bus can
// make poll() throw or fail.
//
// Threading: one thread owns a CanGateway. poll() blocks at most timeout_ms.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "ls_msg.h"

namespace lodestone::transport
{

struct CanGatewayOptions {
	std::string interface = "can0";
	std::vector<std::uint32_t> beacons; ///< ids to listen to from the start
	bool discover = true;               ///< open a socket for any beacon heard on 0x600+n
	std::uint32_t config_retry_ms = 2000;
	std::uint32_t stale_ms = 3000; ///< health older than this: the beacon is "stale"
};

struct BeaconState {
	std::uint32_t id = 0;
	bool have_health = false;
	lodestone_v1_BeaconHealth health{};
	std::uint64_t health_us = 0; ///< gateway clock when it came
	std::uint64_t healths = 0;
	bool config_pending = false;
	lodestone_v1_BeaconConfig config{}; ///< the last one pushed
	std::uint64_t config_sent_us = 0;
	std::uint64_t configs_sent = 0;
};

struct CanGatewayStats {
	std::uint64_t healths = 0, malformed = 0, unexpected = 0;
	std::uint64_t configs_sent = 0, configs_acked = 0, send_errors = 0;
	std::uint64_t bus_off = 0, bus_errors = 0, link_down = 0, reopens = 0;
	std::uint64_t discovered = 0;
};

enum class CanBus {
	down,
	up,
	bus_off
};

class CanGateway
{
      public:
	explicit CanGateway(CanGatewayOptions o);
	~CanGateway();
	CanGateway(const CanGateway &) = delete;
	CanGateway &operator=(const CanGateway &) = delete;

	/// Receive, resend due configs, reopen when due. Blocks at most @p timeout_ms.
	/// @return beacons whose health changed in this call
	std::vector<std::uint32_t> poll(int timeout_ms, std::uint64_t now_us) noexcept;

	/// Push @p c to beacon c.id (sent at once if the bus is up, resent until acknowledged).
	void push_config(const lodestone_v1_BeaconConfig &c, std::uint64_t now_us) noexcept;

	CanBus bus() const noexcept
	{
		return bus_;
	}
	const std::map<std::uint32_t, BeaconState> &beacons() const noexcept
	{
		return beacons_;
	}
	const CanGatewayStats &stats() const noexcept
	{
		return stats_;
	}
	/// "ok", "stale", "config-pending" or "never" for beacon @p id at @p now_us
	std::string status(std::uint32_t id, std::uint64_t now_us) const;

      private:
	bool open_all(std::uint64_t now_us) noexcept;
	bool open_beacon(std::uint32_t id) noexcept;
	void close_all() noexcept;
	void fault(CanBus b, std::uint64_t now_us) noexcept;
	void send_config(BeaconState &b, std::uint64_t now_us) noexcept;
	void on_errors(std::uint64_t now_us) noexcept;
	void on_message(std::uint32_t id, const std::uint8_t *p, std::size_t n,
			std::uint64_t now_us, std::vector<std::uint32_t> &changed) noexcept;

	CanGatewayOptions o_;
	CanBus bus_ = CanBus::down;
	int ifindex_ = 0;
	int raw_fd_ = -1;
	std::map<std::uint32_t, int> fds_; ///< beacon id -> ISO-TP socket
	std::map<std::uint32_t, BeaconState> beacons_;
	std::uint64_t retry_us_ = 0;
	std::uint32_t seq_ = 0;
	CanGatewayStats stats_;
};

} // namespace lodestone::transport
