/* A steering client of `contiplan serve` in C, with plain libzmq (docs/serving.md).
 *
 * It resets its session, steps the head up and sideways one target at a time, prints every
 * reply (one JSON object a line) and closes the session.
 *
 *   apt-get install libzmq3-dev        # Debian/Ubuntu: the header and library
 *   cc examples/serve_client.c -lzmq -o serve_client
 *   contiplan serve --robot sim3 &     # tcp://127.0.0.1:5555
 *   ./serve_client tcp://127.0.0.1:5555 10
 *
 * Exit status 0 when every reply says "ok": true, 1 when one does not, 2 on a socket error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zmq.h>

#define REPLY_BYTES (1 << 20)

/* Send one request; the reply goes to `reply` (NUL-terminated). Returns 0 for "ok": true,
 * 1 for an error reply, -1 when the socket failed or the reply did not come in time. */
static int ask(void *socket, const char *request, char *reply) {
    if (zmq_send(socket, request, strlen(request), 0) < 0) return -1;
    int size = zmq_recv(socket, reply, REPLY_BYTES - 1, 0);
    if (size < 0) return -1;
    reply[size < REPLY_BYTES - 1 ? size : REPLY_BYTES - 1] = '\0';
    printf("%s\n", reply);
    return strstr(reply, "\"ok\": true") == reply + 1 ? 0 : 1;
}

int main(int argc, char **argv) {
    const char *endpoint = argc > 1 ? argv[1] : "tcp://127.0.0.1:5555";
    int steps = argc > 2 ? atoi(argv[2]) : 10;
    void *context = zmq_ctx_new();
    void *socket = zmq_socket(context, ZMQ_REQ);
    int timeout_ms = 10000, linger = 0;
    zmq_setsockopt(socket, ZMQ_RCVTIMEO, &timeout_ms, sizeof timeout_ms);
    zmq_setsockopt(socket, ZMQ_LINGER, &linger, sizeof linger);
    char *reply = malloc(REPLY_BYTES);
    int status = 0;
    if (reply == NULL || zmq_connect(socket, endpoint) != 0) {
        fprintf(stderr, "serve_client: cannot connect to %s\n", endpoint);
        return 2;
    }
    /* The reset reply's "last_point" is the initial tip, where the path starts. */
    int answer = ask(socket, "{\"op\": \"reset\"}", reply);
    double start[3];
    const char *field = strstr(reply, "\"last_point\": [");
    if (answer != 0 || field == NULL ||
        sscanf(field, "\"last_point\": [%lf, %lf, %lf]", &start[0], &start[1], &start[2]) != 3) {
        fprintf(stderr, "serve_client: reset failed\n");
        status = answer < 0 ? 2 : 1;
    }
    char request[256];
    for (int k = 1; k <= steps && status == 0; k++) {
        /* %.17g writes a double that reads back to the same double. */
        snprintf(request, sizeof request,
                 "{\"op\": \"step\", \"target\": [%.17g, %.17g, %.17g]}",
                 start[0] + 0.5 * k, start[1], start[2] + 1.5 * k);
        answer = ask(socket, request, reply);
        if (answer != 0) status = answer < 0 ? 2 : 1;
    }
    if (status != 2 && ask(socket, "{\"op\": \"close\"}", reply) < 0) status = 2;
    free(reply);
    zmq_close(socket);
    zmq_ctx_term(context);
    return status;
}
