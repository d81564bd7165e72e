# The simulated-MCU harness (C on libsimavr; it bridges its own pty).  Needs: simavr, libsimavr-dev.
CC      ?= gcc
CFLAGS  = -O2 -Wall -Wextra -I/usr/include/simavr
LDLIBS  = -lsimavr -lpthread -lutil

heliport_sim: heliport_sim.c
	$(CC) $(CFLAGS) -o $@ $< $(LDLIBS)

.PHONY: clean
clean:
	rm -f heliport_sim
