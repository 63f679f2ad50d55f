/* SPDX-License-Identifier: BSD-3-Clause */
/* lodestone-beacon: answers the tags' ranging exchanges. See app_main.c. */
#include "app_main.h"

int main(int argc, char **argv)
{
	return app_main(NODE_BEACON, argc, argv);
}
