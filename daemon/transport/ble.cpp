// SPDX-License-Identifier: BSD-3-Clause
#include "transport/ble.hpp"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "bt_link.h"

namespace lodestone::transport
{

namespace
{

std::int64_t ms_now()
{
	return std::chrono::duration_cast<std::chrono::milliseconds>(
		       std::chrono::steady_clock::now().time_since_epoch())
		.count();
}

void put16(std::vector<std::uint8_t> &v, std::uint16_t x)
{
	v.push_back(static_cast<std::uint8_t>(x & 0xFF));
	v.push_back(static_cast<std::uint8_t>(x >> 8));
}

std::uint16_t get16(const std::uint8_t *p)
{
	return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}

} // namespace

BleTag::BleTag(BleTagOptions o) : o_(std::move(o))
{
}

BleTag::~BleTag()
{
	if (fd_ >= 0) {
		close(fd_);
	}
}

void BleTag::drop() noexcept
{
	if (fd_ >= 0) {
		close(fd_);
		fd_ = -1;
		stats_.disconnects++;
	}
	pending_.clear();
	mtu_ = LS_ATT_MTU_DEFAULT;
}

int BleTag::recv_pdu(std::vector<std::uint8_t> &pdu, int timeout_ms) noexcept
{
	pollfd p{fd_, POLLIN, 0};
	int r = ::poll(&p, 1, timeout_ms);

	if (r < 0) {
		return errno == EINTR ? 0 : -errno;
	}
	if (r == 0) {
		return 0;
	}
	pdu.resize(std::size_t{LS_ATT_MTU_MAX} * 2); // room to see an oversize PDU as oversize
	ssize_t n = recv(fd_, pdu.data(), pdu.size(), MSG_DONTWAIT);

	if (n < 0) {
		return errno == EAGAIN || errno == EINTR ? 0 : -errno;
	}
	if (n == 0) {
		return -ECONNRESET;
	}
	pdu.resize(static_cast<std::size_t>(n));
	return 1;
}

int BleTag::request(const std::vector<std::uint8_t> &req, std::uint8_t rsp_op,
		    std::vector<std::uint8_t> &rsp, int timeout_ms) noexcept
{
	if (fd_ < 0) {
		return -ENOTCONN;
	}
	if (send(fd_, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
		return -errno;
	}
	const std::int64_t end = ms_now() + timeout_ms;

	for (;;) {
		std::int64_t left = end - ms_now();

		if (left <= 0) {
			return -ETIMEDOUT;
		}
		int r = recv_pdu(rsp, static_cast<int>(left));

		if (r < 0) {
			return r;
		}
		if (r == 0 || rsp.empty()) {
			continue;
		}
		if (rsp[0] == LS_ATT_NOTIFY) {
			pending_.push_back(rsp); // ours to deliver later, in order
			continue;
		}
		if (rsp[0] == LS_ATT_INDICATE) {
			const std::uint8_t confirm = LS_ATT_CONFIRM;

			(void)send(fd_, &confirm, 1, MSG_NOSIGNAL);
			continue;
		}
		if (rsp[0] == LS_ATT_ERROR_RSP && rsp.size() >= 5 && rsp[1] == req[0]) {
			stats_.att_errors++;
			return -static_cast<int>(0x100 + rsp[4]); // ATT error code, offset
		}
		if (rsp[0] == rsp_op) {
			return 0;
		}
		// Anything else (a stray response): ignore.
	}
}

int BleTag::discover(int timeout_ms) noexcept
{
	std::vector<std::uint8_t> req, rsp;
	int r;

	// MTU (Core v5.3 Vol 3 Part F §3.4.2).
	req = {LS_ATT_MTU_REQ};
	put16(req, o_.mtu);
	if ((r = request(req, LS_ATT_MTU_RSP, rsp, timeout_ms)) != 0) {
		return r;
	}
	if (rsp.size() < 3) {
		return -EPROTO;
	}
	std::uint16_t server = get16(&rsp[1]);

	mtu_ = std::max<std::uint16_t>(LS_ATT_MTU_DEFAULT, std::min(o_.mtu, server));
	// Primary service by UUID (Part G §4.4.2).
	req = {LS_ATT_FIND_BY_TYPE_REQ};
	put16(req, 0x0001);
	put16(req, 0xFFFF);
	put16(req, LS_UUID_PRIMARY_SERVICE);
	req.insert(req.end(), ls_gatt_service_uuid, ls_gatt_service_uuid + 16);
	if ((r = request(req, LS_ATT_FIND_BY_TYPE_RSP, rsp, timeout_ms)) != 0) {
		return r == -(0x100 + LS_ATT_E_NOT_FOUND) ? -ENOENT : r;
	}
	if (rsp.size() < 5) {
		return -EPROTO;
	}
	const std::uint16_t start = get16(&rsp[1]), end = get16(&rsp[3]);
	// Characteristics (Part G §4.6.1): Read By Type 0x2803 until Attribute Not Found.
	struct Chr {
		std::uint16_t decl, value;
		std::uint8_t uuid[16];
		bool u128;
	};
	std::vector<Chr> chars;

	for (std::uint32_t h = start; h <= end;) {
		req = {LS_ATT_READ_BY_TYPE_REQ};
		put16(req, static_cast<std::uint16_t>(h));
		put16(req, end);
		put16(req, LS_UUID_CHARACTERISTIC);
		r = request(req, LS_ATT_READ_BY_TYPE_RSP, rsp, timeout_ms);
		if (r == -(0x100 + LS_ATT_E_NOT_FOUND)) {
			break;
		}
		if (r != 0) {
			return r;
		}
		if (rsp.size() < 2 || (rsp[1] != 7 && rsp[1] != 21)) {
			return -EPROTO;
		}
		const std::size_t len = rsp[1];
		std::uint16_t last = 0;

		for (std::size_t off = 2; off + len <= rsp.size(); off += len) {
			Chr c{};

			c.decl = get16(&rsp[off]);
			c.value = get16(&rsp[off + 3]);
			c.u128 = len == 21;
			std::memcpy(c.uuid, &rsp[off + 5], len - 5);
			chars.push_back(c);
			last = c.decl;
		}
		if (last == 0 || last >= end) {
			break;
		}
		h = last + 1u;
	}
	range_h_ = cccd_h_ = config_h_ = stats_h_ = 0;
	std::uint16_t range_end = end;

	for (std::size_t i = 0; i < chars.size(); i++) {
		const Chr &c = chars[i];

		if (!c.u128) {
			continue;
		}
		if (std::memcmp(c.uuid, ls_gatt_range_uuid, 16) == 0) {
			range_h_ = c.value;
			range_end = i + 1 < chars.size() ? chars[i + 1].decl - 1u : end;
		} else if (std::memcmp(c.uuid, ls_gatt_config_uuid, 16) == 0) {
			config_h_ = c.value;
		} else if (std::memcmp(c.uuid, ls_gatt_stats_uuid, 16) == 0) {
			stats_h_ = c.value;
		}
	}
	if (range_h_ == 0) {
		return -ENOENT;
	}
	// The CCCD among the range characteristic's descriptors (Part G §4.7.1).
	req = {LS_ATT_FIND_INFO_REQ};
	put16(req, static_cast<std::uint16_t>(range_h_ + 1u));
	put16(req, range_end);
	if ((r = request(req, LS_ATT_FIND_INFO_RSP, rsp, timeout_ms)) != 0) {
		return r;
	}
	if (rsp.size() >= 2 && rsp[1] == 1) {
		for (std::size_t off = 2; off + 4 <= rsp.size(); off += 4) {
			if (get16(&rsp[off + 2]) == LS_UUID_CCCD) {
				cccd_h_ = get16(&rsp[off]);
			}
		}
	}
	if (cccd_h_ == 0) {
		return -ENOENT;
	}
	req = {LS_ATT_WRITE_REQ};
	put16(req, cccd_h_);
	put16(req, 0x0001); // notifications on (Part G §3.3.3.3)
	if ((r = request(req, LS_ATT_WRITE_RSP, rsp, timeout_ms)) != 0) {
		return r;
	}
	ls_seq_restart(&seq_);
	return 0;
}

int BleTag::attach(int fd, int timeout_ms) noexcept
{
	if (fd_ >= 0) {
		drop();
	}
	fd_ = fd;
	int r = discover(timeout_ms);

	if (r != 0) {
		drop();
		return connect_failed(r < -0x100 ? -EPROTO : r);
	}
	stats_.connects++;
	return 0;
}

int BleTag::connect_failed(int err) noexcept
{
	stats_.connect_failures++;
	stats_.last_connect_error = err;
	return err;
}

int BleTag::connect_now() noexcept
{
	int idx = bt_index_parse(o_.adapter.c_str());
	std::uint8_t peer[6];

	if (idx < 0 || bt_addr_parse(o_.tag.c_str(), peer) != 0) {
		return connect_failed(-EINVAL);
	}
	bt_mgmt m{};
	int r = bt_mgmt_open(&m, static_cast<std::uint16_t>(idx), 2000);

	if (r != 0) {
		return connect_failed(r);
	}
	r = bt_mgmt_power(&m, true, 2000);
	std::uint8_t local[6];

	std::memcpy(local, m.addr, 6);
	bt_mgmt_close(&m);
	if (r != 0) {
		return connect_failed(r);
	}
	int fd = bt_att_connect(local, peer,
				o_.random_address ? BT_ADDR_LE_RANDOM : BT_ADDR_LE_PUBLIC);

	if (fd < 0) {
		return connect_failed(fd);
	}
	pollfd p{fd, POLLOUT, 0};

	if (::poll(&p, 1, o_.connect_timeout_ms) <= 0) {
		close(fd);
		return connect_failed(-ETIMEDOUT);
	}
	if ((r = bt_att_connect_result(fd)) != 0) {
		close(fd);
		return connect_failed(r);
	}
	return attach(fd, o_.connect_timeout_ms); // counts its own failure
}

bool BleTag::on_notification(const std::vector<std::uint8_t> &pdu, ls_envelope &env) noexcept
{
	stats_.notifications++;
	if (pdu.size() < 3) {
		stats_.short_pdus++;
		return false;
	}
	if (get16(&pdu[1]) != range_h_) {
		stats_.other_handle++;
		return false;
	}
	// PROTOCOL.md: at most MTU - 3 bytes of value; a longer one is not ours to trust.
	if (pdu.size() > mtu_) {
		stats_.oversize++;
		return false;
	}
	if (pdu.size() == 3 || ls_msg_decode(&pdu[3], pdu.size() - 3, &env) != 0) {
		stats_.malformed++;
		return false;
	}
	if (env.which_body == lodestone_v1_Envelope_hello_tag) {
		ls_seq_restart(&seq_);
	}
	int v = ls_seq_check(&seq_, env.seq);

	stats_.duplicate = seq_.duplicate;
	stats_.out_of_order = seq_.out_of_order;
	stats_.lost = seq_.lost;
	if (v < 0) {
		return false;
	}
	stats_.envelopes++;
	return true;
}

bool BleTag::read(ls_envelope &env, int timeout_ms, std::uint64_t now_us) noexcept
{
	if (fd_ < 0) {
		if (now_us < next_try_us_ || o_.tag.empty()) {
			::poll(nullptr, 0, timeout_ms < 20 ? timeout_ms : 20);
			return false;
		}
		next_try_us_ = now_us + std::uint64_t{o_.retry_ms} * 1000u;
		if (connect_now() != 0) {
			return false; // counted, with its reason
		}
	}
	while (!pending_.empty()) {
		std::vector<std::uint8_t> pdu = std::move(pending_.front());

		pending_.pop_front();
		if (on_notification(pdu, env)) {
			return true;
		}
	}
	const std::int64_t end = ms_now() + timeout_ms;

	for (;;) {
		std::vector<std::uint8_t> pdu;
		std::int64_t left = end - ms_now();
		int r = recv_pdu(pdu, left > 0 ? static_cast<int>(left) : 0);

		if (r < 0) {
			drop();
			next_try_us_ = now_us; // try again at once: the tag may just have rebooted
			return false;
		}
		if (r > 0 && !pdu.empty()) {
			if (pdu[0] == LS_ATT_NOTIFY && on_notification(pdu, env)) {
				return true;
			}
			if (pdu[0] == LS_ATT_INDICATE) {
				const std::uint8_t confirm = LS_ATT_CONFIRM;

				(void)send(fd_, &confirm, 1, MSG_NOSIGNAL);
			} else if (pdu[0] != LS_ATT_NOTIFY) {
				stats_.notifications++;
				stats_.short_pdus += pdu.size() < 3 ? 1u : 0u;
			}
		}
		if (left <= 0) {
			return false;
		}
	}
}

int BleTag::read_value(std::uint16_t handle, std::vector<std::uint8_t> &v, int timeout_ms) noexcept
{
	std::vector<std::uint8_t> req{LS_ATT_READ_REQ}, rsp;

	if (handle == 0) {
		return -ENOENT;
	}
	put16(req, handle);
	int r = request(req, LS_ATT_READ_RSP, rsp, timeout_ms);

	if (r != 0) {
		return r < -0x100 ? -EPROTO : r;
	}
	v.assign(rsp.begin() + 1, rsp.end());
	// Long values: Read Blob until a short answer (Part G §4.8.3).
	while (rsp.size() == mtu_) {
		req = {LS_ATT_READ_BLOB_REQ};
		put16(req, handle);
		put16(req, static_cast<std::uint16_t>(v.size()));
		if ((r = request(req, LS_ATT_READ_BLOB_RSP, rsp, timeout_ms)) != 0) {
			return r < -0x100 ? -EPROTO : r;
		}
		v.insert(v.end(), rsp.begin() + 1, rsp.end());
	}
	return 0;
}

int BleTag::read_config(lodestone_v1_BeaconConfig &c, int timeout_ms) noexcept
{
	std::vector<std::uint8_t> v;
	ls_envelope env;
	int r = read_value(config_h_, v, timeout_ms);

	if (r != 0) {
		return r;
	}
	if (ls_msg_decode(v.data(), v.size(), &env) != 0 ||
	    env.which_body != lodestone_v1_Envelope_beacon_config_tag) {
		return -EBADMSG;
	}
	c = env.body.beacon_config;
	return 0;
}

int BleTag::read_stats(lodestone_v1_LinkStats &s, int timeout_ms) noexcept
{
	std::vector<std::uint8_t> v;
	ls_envelope env;
	int r = read_value(stats_h_, v, timeout_ms);

	if (r != 0) {
		return r;
	}
	if (ls_msg_decode(v.data(), v.size(), &env) != 0 ||
	    env.which_body != lodestone_v1_Envelope_stats_tag) {
		return -EBADMSG;
	}
	s = env.body.stats;
	return 0;
}

int BleTag::write_config(const lodestone_v1_BeaconConfig &c, int timeout_ms) noexcept
{
	ls_envelope env{};
	std::uint8_t buf[LS_ATT_MTU_MAX];
	std::size_t n = 0;

	if (config_h_ == 0) {
		return -ENOENT;
	}
	env.which_body = lodestone_v1_Envelope_beacon_config_tag;
	env.body.beacon_config = c;
	if (ls_msg_encode(&env, buf, sizeof(buf), &n) != 0 || n + 3 > mtu_) {
		return -EMSGSIZE;
	}
	std::vector<std::uint8_t> req{LS_ATT_WRITE_REQ}, rsp;

	put16(req, config_h_);
	req.insert(req.end(), buf, buf + n);
	int r = request(req, LS_ATT_WRITE_RSP, rsp, timeout_ms);

	if (r == -(0x100 + LS_ATT_E_CONFIG_REFUSED)) {
		return -EPERM;
	}
	return r < -0x100 ? -EPROTO : r;
}

} // namespace lodestone::transport
