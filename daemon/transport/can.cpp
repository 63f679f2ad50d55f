// SPDX-License-Identifier: BSD-3-Clause
#include "transport/can.hpp"

#include <cerrno>
#include <cstring>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/isotp.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "ls_link.h"

namespace lodestone::transport
{

namespace
{
constexpr std::uint64_t kRetryUs = 1000000;
}

CanGateway::CanGateway(CanGatewayOptions o) : o_(std::move(o))
{
	for (std::uint32_t id : o_.beacons) {
		if (id <= LS_CAN_MAX_BEACON) {
			beacons_[id].id = id;
		}
	}
}

CanGateway::~CanGateway()
{
	close_all();
}

void CanGateway::close_all() noexcept
{
	for (auto &[id, fd] : fds_) {
		close(fd);
	}
	fds_.clear();
	if (raw_fd_ >= 0) {
		close(raw_fd_);
		raw_fd_ = -1;
	}
}

void CanGateway::fault(CanBus b, std::uint64_t now_us) noexcept
{
	close_all();
	bus_ = b;
	retry_us_ = now_us + kRetryUs;
}

bool CanGateway::open_beacon(std::uint32_t id) noexcept
{
	sockaddr_can a{};
	int fd = socket(PF_CAN, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_ISOTP);

	if (fd < 0) {
		return false;
	}
	a.can_family = AF_CAN;
	a.can_ifindex = ifindex_;
	a.can_addr.tp.rx_id = ls_can_beacon_tx_id(id);
	a.can_addr.tp.tx_id = ls_can_beacon_rx_id(id);
	if (bind(fd, reinterpret_cast<sockaddr *>(&a), sizeof(a)) != 0) {
		close(fd);
		return false;
	}
	fds_[id] = fd;
	return true;
}

bool CanGateway::open_all(std::uint64_t now_us) noexcept
{
	unsigned idx = if_nametoindex(o_.interface.c_str());

	if (idx == 0) {
		retry_us_ = now_us + kRetryUs;
		return false;
	}
	ifindex_ = static_cast<int>(idx);
	// Error frames always; with discovery also the first frames of unknown beacons.
	raw_fd_ = socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
	if (raw_fd_ >= 0) {
		can_err_mask_t mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED;
		can_filter f{};

		f.can_id = LS_CAN_TO_GATEWAY_BASE;
		f.can_mask = 0x700u | CAN_EFF_FLAG | CAN_RTR_FLAG; // 0x600 .. 0x6FF, standard
		sockaddr_can a{};

		a.can_family = AF_CAN;
		a.can_ifindex = ifindex_;
		if (setsockopt(raw_fd_, SOL_CAN_RAW, CAN_RAW_FILTER, &f,
			       o_.discover ? sizeof(f) : 0) != 0 ||
		    setsockopt(raw_fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof(mask)) !=
			    0 ||
		    bind(raw_fd_, reinterpret_cast<sockaddr *>(&a), sizeof(a)) != 0) {
			close(raw_fd_);
			raw_fd_ = -1;
		}
	}
	for (auto &[id, b] : beacons_) {
		if (!open_beacon(id)) {
			fault(CanBus::down, now_us);
			return false;
		}
	}
	bus_ = CanBus::up;
	stats_.reopens++;
	// Configs not yet acknowledged go out again now.
	for (auto &[id, b] : beacons_) {
		if (b.config_pending) {
			send_config(b, now_us);
		}
	}
	return true;
}

void CanGateway::send_config(BeaconState &b, std::uint64_t now_us) noexcept
{
	auto it = fds_.find(b.id);

	if (it == fds_.end()) {
		return;
	}
	ls_envelope env{};
	std::uint8_t buf[LS_CAN_MAX_MESSAGE];
	std::size_t n = 0;

	env.seq = ++seq_;
	env.sent_us = now_us;
	env.which_body = lodestone_v1_Envelope_beacon_config_tag;
	env.body.beacon_config = b.config;
	if (ls_msg_encode(&env, buf, sizeof(buf), &n) != 0) {
		return;
	}
	b.config_sent_us = now_us;
	if (::write(it->second, buf, n) == static_cast<ssize_t>(n)) {
		b.configs_sent++;
		stats_.configs_sent++;
		return;
	}
	if (errno == EAGAIN) {
		return; // a transfer to this beacon is still going: the retry timer resends
	}
	stats_.send_errors++;
	if (errno == ENETDOWN || errno == ENODEV || errno == ENXIO) {
		stats_.link_down++;
		fault(CanBus::down, now_us);
	}
}

void CanGateway::push_config(const lodestone_v1_BeaconConfig &c, std::uint64_t now_us) noexcept
{
	if (c.id > LS_CAN_MAX_BEACON) {
		return;
	}
	BeaconState &b = beacons_[c.id];

	b.id = c.id;
	b.config = c;
	b.config_pending = true;
	if (bus_ == CanBus::up && fds_.find(c.id) == fds_.end() && !open_beacon(c.id)) {
		return;
	}
	send_config(b, now_us);
}

void CanGateway::on_errors(std::uint64_t now_us) noexcept
{
	can_frame f{};

	while (raw_fd_ >= 0) {
		ssize_t n = ::read(raw_fd_, &f, sizeof(f));

		if (n < 0 && (errno == ENETDOWN || errno == ENODEV)) {
			stats_.link_down++;
			fault(CanBus::down, now_us);
			return;
		}
		if (n != static_cast<ssize_t>(sizeof(f))) {
			return;
		}
		if (f.can_id & CAN_ERR_FLAG) {
			if (f.can_id & CAN_ERR_BUSOFF) {
				stats_.bus_off++;
				fault(CanBus::bus_off, now_us);
				return;
			}
			if (!(f.can_id & CAN_ERR_RESTARTED)) {
				stats_.bus_errors++;
			}
			continue;
		}
		// A data frame on 0x600 + n from a beacon without a socket: open one.
		std::uint32_t id = (f.can_id & CAN_SFF_MASK) - LS_CAN_TO_GATEWAY_BASE;

		if (o_.discover && id <= LS_CAN_MAX_BEACON && fds_.find(id) == fds_.end()) {
			if (open_beacon(id)) {
				beacons_[id].id = id;
				stats_.discovered++;
			}
		}
	}
}

void CanGateway::on_message(std::uint32_t id, const std::uint8_t *p, std::size_t n,
			    std::uint64_t now_us, std::vector<std::uint32_t> &changed) noexcept
{
	ls_envelope env;

	if (ls_msg_decode(p, n, &env) != 0) {
		stats_.malformed++;
		return;
	}
	if (env.which_body != lodestone_v1_Envelope_beacon_health_tag ||
	    env.body.beacon_health.id != id) {
		stats_.unexpected++;
		return;
	}
	BeaconState &b = beacons_[id];

	b.id = id;
	b.have_health = true;
	b.health = env.body.beacon_health;
	b.health_us = now_us;
	b.healths++;
	stats_.healths++;
	if (b.config_pending && b.health.config_version == b.config.config_version) {
		b.config_pending = false;
		stats_.configs_acked++;
	}
	changed.push_back(id);
}

std::vector<std::uint32_t> CanGateway::poll(int timeout_ms, std::uint64_t now_us) noexcept
{
	std::vector<std::uint32_t> changed;

	if (bus_ != CanBus::up) {
		if (now_us < retry_us_ || !open_all(now_us)) {
			::poll(nullptr, 0, timeout_ms);
			return changed;
		}
	}
	std::vector<pollfd> p;
	std::vector<std::uint32_t> ids;

	if (raw_fd_ >= 0) {
		p.push_back({raw_fd_, POLLIN, 0});
		ids.push_back(UINT32_MAX);
	}
	for (auto &[id, fd] : fds_) {
		p.push_back({fd, POLLIN, 0});
		ids.push_back(id);
	}
	if (::poll(p.data(), p.size(), timeout_ms) < 0) {
		return changed;
	}
	for (std::size_t i = 0; i < p.size() && bus_ == CanBus::up; i++) {
		if (p[i].revents == 0) {
			continue;
		}
		if (ids[i] == UINT32_MAX) {
			on_errors(now_us);
			continue;
		}
		std::uint8_t buf[LS_CAN_MAX_MESSAGE];

		for (;;) {
			auto it = fds_.find(ids[i]);

			if (it == fds_.end()) {
				break;
			}
			ssize_t n = ::read(it->second, buf, sizeof(buf));

			if (n >= 0) {
				on_message(ids[i], buf, static_cast<std::size_t>(n), now_us,
					   changed);
				continue;
			}
			if (errno == EAGAIN || errno == EINTR) {
				break;
			}
			// A failed transfer to this beacon (no flow control: ECOMM), or the link.
			stats_.send_errors++;
			if (errno == ENETDOWN || errno == ENODEV) {
				stats_.link_down++;
				fault(CanBus::down, now_us);
			}
			break;
		}
	}
	if (bus_ == CanBus::up) {
		const std::uint64_t retry = std::uint64_t{o_.config_retry_ms} * 1000u;

		for (auto &[id, b] : beacons_) {
			if (b.config_pending && now_us - b.config_sent_us >= retry) {
				send_config(b, now_us);
			}
		}
	}
	return changed;
}

std::string CanGateway::status(std::uint32_t id, std::uint64_t now_us) const
{
	auto it = beacons_.find(id);

	if (it == beacons_.end() || !it->second.have_health) {
		return "never";
	}
	const BeaconState &b = it->second;

	if (now_us - b.health_us > std::uint64_t{o_.stale_ms} * 1000u) {
		return "stale";
	}
	return b.config_pending ? "config-pending" : "ok";
}

} // namespace lodestone::transport
