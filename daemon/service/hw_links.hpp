// SPDX-License-Identifier: BSD-3-Clause
//
// HwLinks: lodestoned's hardware transports (daemon/transport/), each on its own thread, wired
// into the service without changing how sessions work:
//   usb  a UsbBridge (libusb): every phone on a USB cable becomes an ordinary TCP connection to
//        the daemon's own listener (Hello, token, session resume) — the same session code as
//        Wi-Fi; unplug closes that connection, replug opens a new one.
//   hid  a HidTag (hidapi): RangeReports from a tag on the gateway's USB port, handed to the
//        I/O thread (on_range) for the session of the configured device (`hid.device`).
//   can  a CanGateway (SocketCAN + ISO-TP): each beacon health that changed is handed to the I/O
//        thread (on_health: store, MQTT); configurations from push_configs() go out over ISO-TP
//        and are resent until the beacon's health echoes their version.
// Faults (unplug mid-transfer, bus-off, link down) are counted and logged here and recovered
// inside the transports; nothing a device does reaches the I/O thread except data.
//
// Threading: the constructor starts the threads, the destructor stops and joins them (each
// blocks at most ~200 ms). on_range / on_health run on the transport threads and must be
// thread-safe (the server queues and wakes its loop). push_configs() and stats_json() may be
// called from any thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "ls_msg.h"

namespace lodestone::service
{

struct HwLinksOptions {
	std::string daemon; ///< HOST:PORT of the daemon's listener (the USB bridge connects here)
	bool usb_bridge = false;
	std::uint16_t usb_vid = 0, usb_pid = 0; ///< 0: any
	bool hid = false;
	std::uint16_t hid_vid = 0x1d6b, hid_pid = 0x0104;
	std::string hid_path;
	std::string can_interface; ///< empty: no CAN gateway
	bool can_discover = true;
};

class HwLinks
{
      public:
	using RangeFn = std::function<void(const lodestone_v1_RangeReport &)>;
	using HealthFn = std::function<void(const lodestone_v1_BeaconHealth &)>;

	/// Starts a thread per enabled link. @throws std::runtime_error (hidapi/libusb init)
	HwLinks(const HwLinksOptions &o, RangeFn on_range, HealthFn on_health);
	~HwLinks();
	HwLinks(const HwLinks &) = delete;
	HwLinks &operator=(const HwLinks &) = delete;

	/// Configurations for the beacons on CAN (replaces any not yet sent). Thread-safe.
	void push_configs(std::vector<lodestone_v1_BeaconConfig> c);

	/// {"usb": {...}, "hid": {...}, "can": {"bus": ..., "beacons": [...]}} (enabled links
	/// only), counters and state as of the transports' last turn. Thread-safe.
	std::string stats_json() const;

      private:
	void run_usb();
	void run_hid();
	void run_can();
	void run_can_loop();

	HwLinksOptions o_;
	RangeFn on_range_;
	HealthFn on_health_;
	std::atomic<bool> stop_{false};
	mutable std::mutex mu_;
	std::string usb_json_, hid_json_, can_json_; ///< guarded by mu_
	std::vector<lodestone_v1_BeaconConfig> configs_;
	bool configs_new_ = false;
	std::vector<std::thread> threads_;
};

/// The configuration lodestoned pushes to a beacon from its store entry: id, position,
/// antenna delays (@p default_delay when the store has 0), TDMA slot (the store's, or its
/// index in @p all when every slot is 0) of as many slots as beacons, and a config_version
/// that changes whenever any of these does (never 0).
std::vector<lodestone_v1_BeaconConfig>
beacon_configs(const std::vector<lodestone_v1_BeaconInfo> &all, std::uint32_t default_delay,
	       std::uint32_t slot_us, std::uint32_t channel);

} // namespace lodestone::service
