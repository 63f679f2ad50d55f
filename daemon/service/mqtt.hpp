// SPDX-License-Identifier: BSD-3-Clause
//
// Mqtt: lodestoned's connection to an MQTT broker (libmosquitto, its own network thread).
// Publishing is thread-safe and never blocks the caller: while the broker is unreachable
// messages are dropped and counted (the retained topics are published again on reconnect by
// the owner's on_connect). Subscriptions are renewed on every (re)connect. Received messages
// are handed to on_message on libmosquitto's thread; the owner moves them to its own.
//
// Topics and payloads: daemon/README.md ("MQTT").
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

struct mosquitto;
struct mosquitto_message;

namespace lodestone::service
{

struct MqttOptions {
	std::string host;
	int port = 1883;
	std::string client_id;
	std::string ca_file, cert_file, key_file; ///< TLS when ca_file is set
	std::string username, password;
	int keepalive_s = 30;
	std::string will_topic, will_payload; ///< retained last will
};

class Mqtt
{
      public:
	using OnMessage = std::function<void(const std::string &topic,
					     const std::vector<std::uint8_t> &payload)>;
	using OnConnect = std::function<void()>;

	/// @throws std::runtime_error when libmosquitto rejects the options (TLS files, ...)
	Mqtt(const MqttOptions &o, OnConnect on_connect, OnMessage on_message);
	~Mqtt();
	Mqtt(const Mqtt &) = delete;
	Mqtt &operator=(const Mqtt &) = delete;

	/// Start connecting (asynchronously; retries forever).
	void start();
	void stop();

	void subscribe(const std::string &pattern, int qos);
	void publish(const std::string &topic, const void *payload, std::size_t len, int qos,
		     bool retain);
	void publish(const std::string &topic, const std::string &payload, int qos, bool retain)
	{
		publish(topic, payload.data(), payload.size(), qos, retain);
	}

	bool connected() const noexcept
	{
		return connected_.load();
	}
	std::uint64_t published() const noexcept
	{
		return published_.load();
	}
	std::uint64_t dropped() const noexcept
	{
		return dropped_.load();
	}
	std::uint64_t received() const noexcept
	{
		return received_.load();
	}

      private:
	static void on_connect_cb(mosquitto *, void *self, int rc);
	static void on_disconnect_cb(mosquitto *, void *self, int rc);
	static void on_message_cb(mosquitto *, void *self, const mosquitto_message *m);

	MqttOptions o_;
	OnConnect on_connect_;
	OnMessage on_message_;
	mosquitto *m_ = nullptr;
	std::mutex sub_mu_;
	std::vector<std::pair<std::string, int>> subs_;
	std::atomic<bool> connected_{false}, started_{false};
	std::atomic<std::uint64_t> published_{0}, dropped_{0}, received_{0};
};

} // namespace lodestone::service
