// SPDX-License-Identifier: BSD-3-Clause
//
// BleTag: the phone's side of the tag's BLE relay (proto/PROTOCOL.md "BLE GATT relay"), a GATT
// client over the kernel's L2CAP ATT channel (firmware/ble/bt_link.h; no bluetoothd needed).
//
// Connect: power the local controller, connect to the tag's address, exchange the MTU (we
// offer 247), discover the Lodestone service by UUID and its characteristics and the range
// characteristic's CCCD (nothing is assumed about handles), enable notifications. Then every
// notification on the range characteristic is one Envelope.
//
// Bad input: a notification shorter than its header, longer than MTU - 3, on another handle,
// whose value is not an Envelope, or whose Envelope.seq is equal to or below the last one is
// counted in its own counter and skipped. A hello restarts the sequence (a new stream).
//
// Link loss (tag out of range, rebooted) is counted; read() reconnects every retry_ms. The
// connection's notifications restart at seq 1, and the tag's RangeReport.seq shows, end to
// end, what was lost meanwhile.
//
// Threading: one thread owns a BleTag; calls block at most their timeout.
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "ls_link.h"
#include "ls_msg.h"

namespace lodestone::transport
{

struct BleTagOptions {
	std::string adapter = "hci0"; ///< local controller
	std::string tag;              ///< the tag's address, "AA:BB:CC:DD:EE:FF"
	bool random_address = false;  ///< the tag uses an LE random address
	int connect_timeout_ms = 10000;
	std::uint16_t mtu = LS_ATT_MTU_MAX;
	std::uint32_t retry_ms = 1000;
};

struct BleTagStats {
	std::uint64_t connects = 0, connect_failures = 0, disconnects = 0;
	std::uint64_t notifications = 0, envelopes = 0;
	std::uint64_t short_pdus = 0, oversize = 0, other_handle = 0, malformed = 0;
	std::uint64_t duplicate = 0, out_of_order = 0, lost = 0;
	std::uint64_t att_errors = 0; ///< error responses to our requests
	/// Why the last connect failed: -errno (-ETIMEDOUT: the link did not come up within
	/// connect_timeout_ms, or the tag did not answer discovery; -ENOENT: no Lodestone service
	/// there; -EPROTO: another ATT error); 0 before any failure
	int last_connect_error = 0;
};

class BleTag
{
      public:
	explicit BleTag(BleTagOptions o);
	~BleTag();
	BleTag(const BleTag &) = delete;
	BleTag &operator=(const BleTag &) = delete;

	/// Wait up to @p timeout_ms for the next envelope; (re)connects when due.
	/// @return true with @p env set when one was delivered
	bool read(ls_envelope &env, int timeout_ms, std::uint64_t now_us) noexcept;

	/// Read the tag's configuration (config characteristic). @return 0 or -errno
	int read_config(lodestone_v1_BeaconConfig &c, int timeout_ms) noexcept;
	/// Write a configuration. @return 0, -EPERM (refused by the tag), other -errno
	int write_config(const lodestone_v1_BeaconConfig &c, int timeout_ms) noexcept;
	/// Read the tag's relay counters (stats characteristic). @return 0 or -errno
	int read_stats(lodestone_v1_LinkStats &s, int timeout_ms) noexcept;

	/// Use an ATT channel that is already connected (unit tests: a socketpair to the GATT
	/// server core). Runs the discovery. @return 0 or -errno; the fd is owned from now on
	int attach(int fd, int timeout_ms) noexcept;

	bool connected() const noexcept
	{
		return fd_ >= 0;
	}
	std::uint16_t mtu() const noexcept
	{
		return mtu_;
	}
	const BleTagStats &stats() const noexcept
	{
		return stats_;
	}

      private:
	int connect_now() noexcept;
	int connect_failed(int err) noexcept; ///< count a failed connect; @return err
	int discover(int timeout_ms) noexcept;
	int request(const std::vector<std::uint8_t> &req, std::uint8_t rsp_op,
		    std::vector<std::uint8_t> &rsp, int timeout_ms) noexcept;
	int recv_pdu(std::vector<std::uint8_t> &pdu, int timeout_ms) noexcept;
	bool on_notification(const std::vector<std::uint8_t> &pdu, ls_envelope &env) noexcept;
	int read_value(std::uint16_t handle, std::vector<std::uint8_t> &v, int timeout_ms) noexcept;
	void drop() noexcept;

	BleTagOptions o_;
	int fd_ = -1;
	std::uint16_t mtu_ = LS_ATT_MTU_DEFAULT;
	std::uint16_t range_h_ = 0, cccd_h_ = 0, config_h_ = 0, stats_h_ = 0;
	std::deque<std::vector<std::uint8_t>> pending_; ///< notifications that came mid-request
	std::uint64_t next_try_us_ = 0;
	ls_seq seq_{};
	BleTagStats stats_;
};

} // namespace lodestone::transport
