// SPDX-License-Identifier: BSD-3-Clause
//
// HidTag: a tag on USB as a vendor-defined HID device (proto/PROTOCOL.md "USB HID tag"), read
// with hidapi (hidraw backend): one Envelope per 64-byte input report.
//
// Hot-plug: while no device is open, every `rescan_ms` the reader enumerates and opens the
// first device with the configured VID/PID whose usage page is 0xFF00 (or the given hidraw
// path). A read error or hang-up (unplugged mid-transfer) closes it, is counted and logged by
// the caller through stats(), and the next read() looks again: the tag is back as soon as it
// re-enumerates. While the device is quiet, the reader also checks every `rescan_ms` that its
// /sys/class/hidraw entry still exists (the kernel removes it on unplug). Every open starts a
// new stream (ls_seq_restart()), as does a hello.
//
// Bad input: a report shorter or longer than 64 bytes, a length byte of 0 or > 63, bytes that
// are not an Envelope, and an Envelope.seq equal to or below the last one are counted in their
// own counter and skipped; nothing a device sends can make read() fail or throw.
//
// Threading: one thread owns a HidTag. read() blocks at most timeout_ms.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "ls_link.h"
#include "ls_msg.h"

namespace lodestone::transport
{

struct HidTagOptions {
	std::uint16_t vid = 0x1d6b; ///< Linux Foundation (configfs gadgets); see hw/usb/
	std::uint16_t pid = 0x0104; ///< "Multifunction Composite Gadget"
	std::string path;           ///< a hidraw node to use instead of enumerating
	std::uint32_t rescan_ms = 500;
};

struct HidTagStats {
	std::uint64_t reports = 0;   ///< reads that returned data
	std::uint64_t envelopes = 0; ///< delivered
	std::uint64_t short_reports = 0, oversize = 0, bad_length = 0, malformed = 0;
	std::uint64_t duplicate = 0, out_of_order = 0, lost = 0;
	std::uint64_t opens = 0, unplugs = 0, open_failures = 0;
};

class HidTag
{
      public:
	/// @throws std::runtime_error when hidapi cannot initialise
	explicit HidTag(HidTagOptions o);
	~HidTag();
	HidTag(const HidTag &) = delete;
	HidTag &operator=(const HidTag &) = delete;

	/// Wait up to @p timeout_ms for one report. @p now_us paces the rescans (any monotonic
	/// clock in µs). @return true with @p env set when an envelope was delivered
	bool read(ls_envelope &env, int timeout_ms, std::uint64_t now_us) noexcept;

	bool connected() const noexcept;
	/// hidraw node of the open device, empty when none
	const std::string &path() const noexcept
	{
		return open_path_;
	}
	const HidTagStats &stats() const noexcept
	{
		return stats_;
	}
	/// Close the device as if unplugged (tests; a caller that wants to re-enumerate)
	void drop() noexcept;

      private:
	bool try_open(std::uint64_t now_us) noexcept;

	struct Dev;
	HidTagOptions o_;
	std::unique_ptr<Dev> dev_;
	std::string open_path_;
	std::uint64_t next_scan_us_ = 0;
	ls_seq seq_{};
	HidTagStats stats_;
};

} // namespace lodestone::transport
