# The C reference of the quadhil flight controller (docs/controller.md).
#   make            build qc_driver and libqc.so here (or: make OUT=/tmp/qc)
#   qc_tables.h is generated: python -m firmware.control.cgen (from the repo root)
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -pedantic
OUT ?= .

all: $(OUT)/qc_driver $(OUT)/libqc.so

$(OUT):
	mkdir -p $@

$(OUT)/qc_driver: driver.c controller.c controller.h qc_tables.h | $(OUT)
	$(CC) $(CFLAGS) -o $@ driver.c controller.c

$(OUT)/libqc.so: controller.c controller.h qc_tables.h | $(OUT)
	$(CC) $(CFLAGS) -fPIC -shared -o $@ controller.c

clean:
	rm -f $(OUT)/qc_driver $(OUT)/libqc.so

.PHONY: all clean
