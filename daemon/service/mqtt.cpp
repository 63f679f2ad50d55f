// SPDX-License-Identifier: BSD-3-Clause
#include "service/mqtt.hpp"

#include <mosquitto.h>
#include <stdexcept>

#include "service/log.hpp"

namespace lodestone::service
{

namespace
{
struct LibInit {
	LibInit()
	{
		mosquitto_lib_init();
	}
};
} // namespace

Mqtt::Mqtt(const MqttOptions &o, OnConnect on_connect, OnMessage on_message)
    : o_(o), on_connect_(std::move(on_connect)), on_message_(std::move(on_message))
{
	static LibInit init; // libmosquitto's own global set-up, once per process
	m_ = mosquitto_new(o.client_id.c_str(), true, this);
	if (!m_) {
		throw std::runtime_error("mqtt: mosquitto_new failed");
	}
	mosquitto_int_option(m_, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
	mosquitto_connect_callback_set(m_, &Mqtt::on_connect_cb);
	mosquitto_disconnect_callback_set(m_, &Mqtt::on_disconnect_cb);
	mosquitto_message_callback_set(m_, &Mqtt::on_message_cb);
	mosquitto_reconnect_delay_set(m_, 1, 5, false);
	if (!o.username.empty() &&
	    mosquitto_username_pw_set(m_, o.username.c_str(),
				      o.password.empty() ? nullptr : o.password.c_str()) !=
		    MOSQ_ERR_SUCCESS) {
		throw std::runtime_error("mqtt: bad username/password");
	}
	if (!o.ca_file.empty()) {
		const int rc = mosquitto_tls_set(
			m_, o.ca_file.c_str(), nullptr,
			o.cert_file.empty() ? nullptr : o.cert_file.c_str(),
			o.key_file.empty() ? nullptr : o.key_file.c_str(), nullptr);
		if (rc != MOSQ_ERR_SUCCESS) {
			throw std::runtime_error(std::string("mqtt: TLS set-up: ") +
						 mosquitto_strerror(rc));
		}
	}
	if (!o.will_topic.empty()) {
		mosquitto_will_set(m_, o.will_topic.c_str(),
				   static_cast<int>(o.will_payload.size()), o.will_payload.data(),
				   1, true);
	}
}

Mqtt::~Mqtt()
{
	stop();
	mosquitto_destroy(m_);
}

void Mqtt::start()
{
	const int rc = mosquitto_connect_async(m_, o_.host.c_str(), o_.port, o_.keepalive_s);
	if (rc != MOSQ_ERR_SUCCESS) {
		log(Level::error, "mqtt: connect to %s:%d: %s (retrying)", o_.host.c_str(), o_.port,
		    mosquitto_strerror(rc));
	}
	if (mosquitto_loop_start(m_) == MOSQ_ERR_SUCCESS) {
		started_ = true;
	}
}

void Mqtt::stop()
{
	if (!started_.exchange(false)) {
		return;
	}
	mosquitto_disconnect(m_);
	mosquitto_loop_stop(m_, false);
}

void Mqtt::subscribe(const std::string &pattern, int qos)
{
	{
		std::lock_guard<std::mutex> lk(sub_mu_);
		subs_.emplace_back(pattern, qos);
	}
	if (connected_) {
		mosquitto_subscribe(m_, nullptr, pattern.c_str(), qos);
	}
}

void Mqtt::publish(const std::string &topic, const void *payload, std::size_t len, int qos,
		   bool retain)
{
	if (!connected_) {
		dropped_++;
		return;
	}
	const int rc = mosquitto_publish(m_, nullptr, topic.c_str(), static_cast<int>(len), payload,
					 qos, retain);
	if (rc == MOSQ_ERR_SUCCESS) {
		published_++;
	} else {
		dropped_++;
	}
}

void Mqtt::on_connect_cb(mosquitto *m, void *self, int rc)
{
	auto *t = static_cast<Mqtt *>(self);
	if (rc != 0) {
		log(Level::error, "mqtt: broker refused the connection: %s",
		    mosquitto_connack_string(rc));
		return;
	}
	log(Level::info, "mqtt: connected to %s:%d", t->o_.host.c_str(), t->o_.port);
	t->connected_ = true;
	std::vector<std::pair<std::string, int>> subs;
	{
		std::lock_guard<std::mutex> lk(t->sub_mu_);
		subs = t->subs_;
	}
	for (const auto &[p, q] : subs) {
		mosquitto_subscribe(m, nullptr, p.c_str(), q);
	}
	if (t->on_connect_) {
		t->on_connect_();
	}
}

void Mqtt::on_disconnect_cb(mosquitto *, void *self, int rc)
{
	auto *t = static_cast<Mqtt *>(self);
	if (t->connected_.exchange(false) && rc != 0) {
		log(Level::error, "mqtt: lost the broker (%s), reconnecting",
		    mosquitto_strerror(rc));
	}
}

void Mqtt::on_message_cb(mosquitto *, void *self, const struct mosquitto_message *msg)
{
	auto *t = static_cast<Mqtt *>(self);
	t->received_++;
	if (!t->on_message_ || !msg->topic) {
		return;
	}
	const auto *p = static_cast<const std::uint8_t *>(msg->payload);
	std::vector<std::uint8_t> v(p, p + (msg->payloadlen > 0 ? msg->payloadlen : 0));
	t->on_message_(msg->topic, v);
}

} // namespace lodestone::service
