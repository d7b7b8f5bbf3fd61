# Envoy in front of the scene shards: a call carrying the header (gRPC
# metadata) x-dcm-scene: SCENE goes to the shard that owns SCENE. The routes
# below are generated:
#   deploy/tools/shard_of.py --count 3 --envoy-routes --store /store
# (or with scene names); regenerate them when scenes are added. A call without
# the header, or for a scene not listed, goes to shard 0, which answers
# NOT_FOUND (or its --fallback prediction). Upstreams are the per-shard
# Services (kube DNS; the same names work in docker compose), health-checked
# with grpc.health.v1, so draining replicas leave the pool.
static_resources:
  listeners:
    - name: grpc
      address:
        socket_address: {address: 0.0.0.0, port_value: 8080}
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: dcm
                codec_type: AUTO
                http2_protocol_options: {}
                route_config:
                  name: dcm
                  virtual_hosts:
                    - name: dcm
                      domains: ["*"]
                      routes:
                        - match:
                            prefix: /
                            headers:
                              - name: x-dcm-scene
                                string_match:
                                  safe_regex: {regex: '^(eth|students3|zara2)$'}
                          route: {cluster: dcm-shard-0, timeout: 0s}
                        - match:
                            prefix: /
                            headers:
                              - name: x-dcm-scene
                                string_match:
                                  safe_regex: {regex: '^(hotel|synth|zara1)$'}
                          route: {cluster: dcm-shard-2, timeout: 0s}
                        - match: {prefix: /}
                          route: {cluster: dcm-shard-0, timeout: 0s}
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
  clusters:
    - name: dcm-shard-0
      type: STRICT_DNS
      lb_policy: ROUND_ROBIN
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config: {http2_protocol_options: {}}
      load_assignment:
        cluster_name: dcm-shard-0
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: {address: dcm-server-shard-0, port_value: 50051}
      health_checks:
        - timeout: 2s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check: {service_name: ""}
    - name: dcm-shard-1
      type: STRICT_DNS
      lb_policy: ROUND_ROBIN
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config: {http2_protocol_options: {}}
      load_assignment:
        cluster_name: dcm-shard-1
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: {address: dcm-server-shard-1, port_value: 50051}
      health_checks:
        - timeout: 2s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check: {service_name: ""}
    - name: dcm-shard-2
      type: STRICT_DNS
      lb_policy: ROUND_ROBIN
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config: {http2_protocol_options: {}}
      load_assignment:
        cluster_name: dcm-shard-2
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: {address: dcm-server-shard-2, port_value: 50051}
      health_checks:
        - timeout: 2s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check: {service_name: ""}
admin:
  address:
    socket_address: {address: 127.0.0.1, port_value: 9901}
