/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file bt_link.h
 * @brief The Linux Bluetooth sockets the BLE relay needs, without bluetoothd or libbluetooth:
 *        the management interface (HCI_CHANNEL_CONTROL: power, controller address,
 *        advertising) and the L2CAP LE fixed channel of ATT (CID 4).
 *
 * Why not BlueZ's D-Bus API: a tag is a Pi Zero W that does one thing; talking to the kernel
 * directly needs no bluetoothd and no D-Bus daemon, and is the same code in the VM rig (two
 * controllers from `btvirt -L -l2`) and on the tag. bluetoothd, if it runs, must not manage
 * the tag's controller (it also listens on the ATT channel): hw/README.md.
 *
 * The kernel's structures are declared here (they are ABI: the kernel's include/net/bluetooth/ headers,
 * doc/mgmt-api.txt of BlueZ), so the firmware builds for ARMv6/musl without BlueZ headers.
 * Calls may block up to their timeout (set-up only, never the event loop).
 */
#ifndef BT_LINK_H
#define BT_LINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/socket.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef AF_BLUETOOTH
#define AF_BLUETOOTH 31
#endif
#define BT_PROTO_L2CAP      0
#define BT_PROTO_HCI        1
#define BT_SOL_BLUETOOTH    274
#define BT_SOCKOPT_SECURITY 4
#define BT_SECURITY_LOW     1
#define BT_ADDR_LE_PUBLIC   1
#define BT_ADDR_LE_RANDOM   2
#define BT_HCI_DEV_NONE     0xFFFFu
#define BT_HCI_CHANNEL_CTRL 3

/** struct sockaddr_l2 of the kernel (include/net/bluetooth/l2cap.h). */
struct bt_sockaddr_l2 {
	sa_family_t l2_family;
	unsigned short l2_psm;
	uint8_t l2_bdaddr[6]; /**< little-endian: byte 0 is the last of "AA:BB:..:FF" */
	unsigned short l2_cid;
	uint8_t l2_bdaddr_type;
};

/** struct sockaddr_hci of the kernel (include/net/bluetooth/hci_sock.h). */
struct bt_sockaddr_hci {
	sa_family_t hci_family;
	unsigned short hci_dev;
	unsigned short hci_channel;
};

/** Management commands and events used (BlueZ doc/mgmt-api.txt). */
enum {
	BT_MGMT_EV_CMD_COMPLETE = 0x0001,
	BT_MGMT_EV_CMD_STATUS = 0x0002,
	BT_MGMT_OP_READ_INFO = 0x0004,
	BT_MGMT_OP_SET_POWERED = 0x0005,
	BT_MGMT_OP_SET_LE = 0x000D,
	BT_MGMT_OP_ADD_ADVERTISING = 0x003E,
	BT_MGMT_OP_REMOVE_ADVERTISING = 0x003F,
};

enum {
	BT_MGMT_ADV_CONNECTABLE = 1u << 0,
	BT_MGMT_ADV_DISCOV = 1u << 1, /**< general discoverable; the kernel adds the Flags AD */
};

struct bt_mgmt {
	int fd;
	uint16_t index;  /**< controller N of hciN */
	uint8_t addr[6]; /**< its public address, little-endian */
};

/**
 * @brief Open the management socket for controller @p index and read its address.
 * @retval 0 success
 * @retval -ENODEV no such controller
 * @retval -ETIMEDOUT the kernel did not answer
 * @retval -errno socket failure (-EAFNOSUPPORT: no Bluetooth in this kernel)
 */
__attribute__((warn_unused_result)) int bt_mgmt_open(struct bt_mgmt *m, uint16_t index,
						     int timeout_ms);

/** @brief Power the controller on (LE enabled) or off. @return 0 or -errno (-EIO: refused) */
__attribute__((warn_unused_result)) int bt_mgmt_power(struct bt_mgmt *m, bool on, int timeout_ms);

/**
 * @brief Advertise (instance 1, connectable, general discoverable) with @p adv as advertising
 *        data and @p scan as scan response (AD structures, at most 31 bytes each, the Flags AD
 *        left to the kernel). The kernel keeps advertising and resumes after a disconnection.
 * @return 0 or -errno (-EIO: refused by the kernel)
 */
__attribute__((warn_unused_result)) int bt_mgmt_advertise(struct bt_mgmt *m, const uint8_t *adv,
							  size_t adv_len, const uint8_t *scan,
							  size_t scan_len, int timeout_ms);

void bt_mgmt_close(struct bt_mgmt *m);

/** @brief "AA:BB:CC:DD:EE:FF" -> little-endian bytes. @return 0 or -EINVAL */
__attribute__((warn_unused_result)) int bt_addr_parse(const char *s, uint8_t out[6]);

/** @brief Little-endian bytes -> "AA:BB:CC:DD:EE:FF" (18 bytes with the NUL). */
void bt_addr_format(const uint8_t a[6], char out[18]);

/** @brief "hci0" -> 0 (also "0"). @return index or -EINVAL */
int bt_index_parse(const char *s);

/**
 * @brief Listen on the ATT channel of the controller with address @p addr (LE public).
 * @return the listening socket (non-blocking, close-on-exec) or -errno
 */
int bt_att_listen(const uint8_t addr[6]);

/**
 * @brief Start connecting from controller @p local to the ATT channel of @p peer
 *        (@p peer_type BT_ADDR_LE_PUBLIC or _RANDOM). Non-blocking: poll for POLLOUT, then
 *        bt_att_connect_result().
 * @return the socket or -errno
 */
int bt_att_connect(const uint8_t local[6], const uint8_t peer[6], uint8_t peer_type);

/** @brief 0 once connected, -errno when the connection failed, -EINPROGRESS still going. */
int bt_att_connect_result(int fd);

#ifdef __cplusplus
}
#endif
#endif /* BT_LINK_H */
