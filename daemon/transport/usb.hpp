// SPDX-License-Identifier: BSD-3-Clause
//
// UsbPhone: a phone on a USB cable, reached with libusb over two bulk endpoints of a vendor
// interface (class 0xFF, subclass 0x4C 'L', protocol 0x01) that carry the stream framing of
// proto/PROTOCOL.md both ways, the way usbmuxd reaches an iPhone's app over its cable: the
// phone (USB device) sends frames on bulk IN, the gateway answers on bulk OUT. A phone on a
// cable needs no Wi-Fi. proto/PROTOCOL.md "USB phone bridge" has the descriptors.
//
// Hot-plug: while no phone is open, every `rescan_ms` read() enumerates and claims the first
// device with that interface (optionally filtered by VID/PID). A transfer that fails with
// NO_DEVICE, IO or PIPE (unplugged mid-transfer, a reset) closes it; it is counted, and the
// next read() looks again. Timeouts are not errors: bulk IN waits up to the caller's timeout,
// bulk OUT gives up after its own (`write_timeout_ms`, counted) so a phone that stopped
// reading cannot stall the gateway.
//
// UsbBridge pumps bytes between one UsbPhone and a TCP connection to lodestoned (the
// usbmux-style bridge): a new TCP connection per phone connection, closed when the phone goes;
// lodestoned sees an ordinary device connection (Hello, token, session resume on reconnect).
//
// Threading: one thread owns a UsbPhone (and its UsbBridge). Calls block at most their timeout.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

namespace lodestone::transport
{

/// The vendor interface of a Lodestone phone endpoint (PROTOCOL.md "USB phone bridge").
inline constexpr std::uint8_t kUsbClass = 0xFF, kUsbSubclass = 0x4C, kUsbProtocol = 0x01;

struct UsbPhoneOptions {
	std::uint16_t vid = 0; ///< 0: any vendor
	std::uint16_t pid = 0; ///< 0: any product
	std::uint32_t rescan_ms = 500;
	std::uint32_t write_timeout_ms = 1000;
};

struct UsbPhoneStats {
	std::uint64_t opens = 0, unplugs = 0, open_failures = 0;
	std::uint64_t bytes_in = 0, bytes_out = 0;
	std::uint64_t write_timeouts = 0, transfer_errors = 0;
};

class UsbPhone
{
      public:
	/// @throws std::runtime_error when libusb cannot initialise
	explicit UsbPhone(UsbPhoneOptions o);
	~UsbPhone();
	UsbPhone(const UsbPhone &) = delete;
	UsbPhone &operator=(const UsbPhone &) = delete;

	/// Read what the phone sent, waiting up to @p timeout_ms; (re)connects when due.
	/// @return bytes read (0: none yet, or no phone)
	std::size_t read(std::uint8_t *buf, std::size_t cap, int timeout_ms,
			 std::uint64_t now_us) noexcept;
	/// Send @p len bytes. @return 0, -ENOTCONN (no phone), -ETIMEDOUT (not all taken in
	/// write_timeout_ms; the phone was not dropped), -ENODEV (it went away: dropped)
	int write(const std::uint8_t *buf, std::size_t len) noexcept;

	bool connected() const noexcept;
	/// "bus-port" of the open phone, empty when none; changes on every (re)connect
	const std::string &where() const noexcept
	{
		return where_;
	}
	/// Number of the current connection (1, 2, ...); 0 when none
	std::uint64_t connection() const noexcept
	{
		return connected() ? stats_.opens : 0;
	}
	const UsbPhoneStats &stats() const noexcept
	{
		return stats_;
	}
	/// Reset the phone's USB connection (it starts a new stream, Hello first) and close it;
	/// the next read() finds it again as a new connection. No-op without a phone.
	void reset() noexcept;

      private:
	bool try_open(std::uint64_t now_us) noexcept;
	void drop() noexcept;

	struct Impl;
	UsbPhoneOptions o_;
	std::unique_ptr<Impl> p_;
	std::string where_;
	std::uint64_t next_scan_us_ = 0;
	UsbPhoneStats stats_;
};

struct UsbBridgeStats {
	std::uint64_t connections = 0; ///< TCP connections made for phone connections
	std::uint64_t connect_failures = 0;
	std::uint64_t to_daemon = 0, to_phone = 0; ///< bytes
	std::uint64_t dropped_to_phone = 0;        ///< bytes the phone did not take in time
	std::uint64_t daemon_closed = 0; ///< lodestoned closed a connection: the phone was reset
};

class UsbBridge
{
      public:
	/// @param daemon "HOST:PORT" of lodestoned's device listener
	UsbBridge(UsbPhone &phone, std::string daemon);
	~UsbBridge();
	UsbBridge(const UsbBridge &) = delete;
	UsbBridge &operator=(const UsbBridge &) = delete;

	/// One round: phone -> daemon (up to @p timeout_ms), daemon -> phone. Never throws.
	void pump(int timeout_ms, std::uint64_t now_us) noexcept;
	const UsbBridgeStats &stats() const noexcept
	{
		return stats_;
	}

      private:
	void close_tcp() noexcept;
	UsbPhone &phone_;
	std::string daemon_;
	int fd_ = -1;
	std::uint64_t conn_ = 0; ///< phone connection the TCP connection belongs to
	UsbBridgeStats stats_;
};

} // namespace lodestone::transport
