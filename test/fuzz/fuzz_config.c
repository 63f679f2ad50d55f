/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * libFuzzer: arbitrary bytes as a configuration file. Invariants: no crash or over-read (the
 * parser gets exactly `size` bytes, no terminator); a refused file names a line within the file
 * and leaves defaults behind; an accepted file passes node_config_check() and gives the TWR
 * core a configuration it accepts.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "twr.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct node_config c;
	struct config_error e;
	char msg[256];
	char *copy = malloc(size ? size : 1);

	if (copy == NULL) {
		return 0;
	}
	memcpy(copy, data, size); /* exactly size bytes: ASan catches any read past the end */
	int ret = node_config_parse(copy, size, "fuzz.conf", &c, &e);

	if (ret != 0) {
		unsigned lines = 1;

		for (size_t i = 0; i < size; i++) {
			lines += data[i] == '\n';
		}
		if (e.line > lines || c.id != 0) {
			abort();
		}
		(void)config_error_format(&e, msg, sizeof(msg));
	} else {
		struct config_error e2;
		struct twr_config tc;
		struct twr t;

		if (node_config_check(&c, &e2) != 0) {
			abort();
		}
		node_twr_config(&c, &tc);
		if (twr_init(&t, &tc) != 0) {
			abort();
		}
	}
	free(copy);
	return 0;
}
